"""The quadrotor model, the NMPC-CBF problem, its solvers and the worker process."""
