"""A vehicle's own conversion factors from OBD-II data: driving logs, live recording from an
ELM327 adapter, calibration against the traffic classes' drive cycles, and modelled logs."""
