"""The time integrators' names and orders (a light module: the command line's parser reads it)."""

#: The integrators (``auto`` picks taylor or cn by the stability limit).
INTEGRATORS = ("auto", "taylor", "cn", "bdf2")
#: The orders of the Taylor integrator (the DTM in time).
TAYLOR_ORDERS = tuple(range(1, 9))
#: The Taylor order ``auto`` and ``taylor`` use unless told.
DEFAULT_TAYLOR_ORDER = 4
#: Implicit integrators and their orders.
IMPLICIT_ORDERS = {"cn": 2, "bdf2": 2}
