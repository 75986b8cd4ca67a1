"""C stubs of vendor libraries (OpenHaptics ``libHD.so``, our SenseGlove shim), compiled at test time.

:func:`build.build_stub` compiles one with the system C compiler into a temporary directory; the real
ctypes drivers then load it through their ``library=`` setting. Nothing compiled is ever committed.
"""
