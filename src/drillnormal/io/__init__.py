"""File formats at the edges of the library: the one place for millimetres and degrees.

Nothing in here opens a serial port or a viewer.
"""
