"""Offline analyses of recorded measurements (no station, no database): measurement-system analysis (msa)."""
