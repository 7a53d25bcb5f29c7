"""The use cases, one function each, called by the command line and the web routes alike.

Commands and routes parse, call one of these and render; the work is done here, once, in one
transaction per use case, audited as the actor they are given. Each module imports only what
its use cases need, so that a short command stays a short start (docs/benchmarks.md).
"""
