"""Training over episodes and over seeds (as one batch), shared inside a reproduction,
and the worker processes that run jobs."""
