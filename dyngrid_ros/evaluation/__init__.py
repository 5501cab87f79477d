"""
Lab code: how good the maps are and how fast they change.

The echo test, the scene and path metrics, the cell dynamics (TSO, TSH), the
closed loop and the pictures. The nodes never import it.
"""
