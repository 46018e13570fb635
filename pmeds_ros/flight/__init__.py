"""Flights in one process: the cores the nodes wrap, flown together with no middleware.

:func:`fly` (:mod:`.inprocess`) flies a scenario file as the lockstep graph flies it;
:mod:`.harness` holds the supervisor-core tests' simpler plants.
"""

from pmeds_ros.flight.inprocess import fly, FlightResult, InProcessFlight, node_values

__all__ = ['fly', 'FlightResult', 'InProcessFlight', 'node_values']
