"""Drivers: computations that run the linear discretisation of the runtime more than once (an
error estimate from a second, higher-order solve; later Newton's method, continuation and time
stepping). They sit above the runtime and below the front doors."""
