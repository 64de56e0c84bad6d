"""Planning as a service over HTTP (``ppgp serve``): the planning side behind a network boundary.

The owner's machine keeps the true part; only the upload package crosses the wire. The modules
here import :mod:`planner.service` and :mod:`planner.package` (and the web stack) and nothing
of ``planner.owner``, ``sim`` or a mesh loader; the server process does not even import the
geometry libraries: planning runs in worker processes (:mod:`planner.service.http.worker`).

- :mod:`~planner.service.http.tokens`: bearer tokens, stored hashed in a tokens file;
- :mod:`~planner.service.http.store`: the job table (SQLite) and the job files in the data
  folder, which survive a crash;
- :mod:`~planner.service.http.runner`: the worker processes that plan queued jobs;
- :mod:`~planner.service.http.app`: the FastAPI application (routes, refusals, OpenAPI);
- :mod:`~planner.service.http.server`: ``serve()``, uvicorn on a socket.

docs/service.md describes the API, its refusals and how to run it behind a TLS proxy.
"""
