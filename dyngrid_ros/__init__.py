"""dyngrid_ros: dynamic local occupancy grids from a sonar ring."""

__version__ = '0.1.0'
