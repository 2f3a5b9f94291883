"""The operator's station: a web interface for the line (``tiptrack station serve``, docs/station-interface.md).

* ``auth.py``: the users file (hashed passwords, roles operator < technician < engineer), HTTP Basic
  credentials, CSRF tokens, and the rule that only a loopback address may go without authentication;
* ``operator.py``: the web operator, an ``Operator`` whose prompts are answered in the browser;
* ``live.py``: the live state of a run (a ``RunUi`` of the runner, the log tail, the measurements as each
  phase ends), versioned for server-sent events;
* ``service.py``: starts runs through the runner shared with ``tiptrack run``, aborts and re-homes;
* ``history.py``: recent runs and today's yield from the results database;
* ``app.py``: the Starlette application (pages, server-sent events, the state-changing requests).

It never builds a station: the command line hands it the factory's opener, as ``tiptrack run`` does.
"""
