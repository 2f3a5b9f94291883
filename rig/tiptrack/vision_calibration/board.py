"""Chessboard target given on the command line: ``--board 9x6`` (inner corners) and ``--square 24mm``."""

from __future__ import annotations

import re
from dataclasses import dataclass

from tiptrack.errors import InputError
from tiptrack.units import parse_length


@dataclass(frozen=True)
class BoardSpec:
    inner_cols: int
    inner_rows: int
    square_m: float

    @classmethod
    def parse(cls, board: str, square: str) -> "BoardSpec":
        match = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", board)
        if not match:
            raise InputError("not a board size; use inner corners as COLSxROWS, e.g. 9x6", where="--board", value=board)
        cols, rows = int(match.group(1)), int(match.group(2))
        if cols < 2 or rows < 2:
            raise InputError("a board needs at least 2x2 inner corners", where="--board", value=board)
        return cls(cols, rows, parse_length(square, where="--square"))

    def to_core(self):  # -> tiptrack._core.ChessboardSpec
        from tiptrack import _core

        return _core.ChessboardSpec(self.inner_cols, self.inner_rows, self.square_m)
