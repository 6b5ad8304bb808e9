"""The resident worker: start-up paid once per pipeline, not once per command.

A Makefile that runs bakery once per file pays, per command, the interpreter, the imports
(numpy, OpenImageIO, numba: about a second) and numba's loading of its cached kernels before
any work. The worker pays them once per user and install:

* The ``bakery`` command (:mod:`bakery.worker.client`, standard library only) computes its
  :func:`~bakery.worker.identity.identity` (bakery's version, the installed code's files,
  the interpreter, the environment variables read at import) and connects to the worker's
  socket. It hands over its argument vector, working folder, environment, umask and its
  standard streams (the file descriptors themselves), then waits for the exit code.
* The worker (:mod:`bakery.worker.server`) holds the imported modules and the kernels its
  commands have loaded. For each request it forks a child that takes the client's streams,
  folder, environment and umask and runs :func:`bakery.cli.main` exactly as the command
  would run in its own process: same messages, files, bytes and exit codes. A child per
  request keeps commands apart (nothing one leaves behind reaches the next) and runs
  concurrent requests in parallel, up to the cores; more wait their turn.
* Safe by construction: the socket lives in a folder only the user can open (mode 0700,
  checked on every use), the worker serves only its own user (the peer's credentials), and
  a client whose identity differs from the worker's is refused; the worker then exits and
  the client starts a new one.
* Never a reason for a bake to fail: when there is no worker, when it does not answer
  within :data:`~bakery.worker.client.ANSWER_S`, refuses, or dies before the command
  finishes, the client runs the command in its own process (it first starts a worker in the
  background, for the commands that follow).
* A Ctrl-C or SIGTERM on the client is forwarded to the child, which stops as an in-process
  run does (exit 130 or 143, nothing half-written). A client that goes away is taken as a
  SIGTERM.
* The worker exits after ``BAKERY_WORKER_IDLE`` seconds without a request (default 600);
  ``BAKERY_WORKER=off`` runs every command in its own process. ``bakery worker status``,
  ``start`` and ``stop`` show, start and stop it.

Kernels: a child reports the numba kernels (and argument types) it loaded; the worker loads
the same ones from numba's disk cache between requests, so the next child inherits them
compiled. numba kernels never use ``parallel=True``: numba's OpenMP threading layer cannot
run in a forked child once it has started, so kernels are ``nogil`` and run on threads
(:func:`bakery.ops.parallel.run_blocks`).
"""
