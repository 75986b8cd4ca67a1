"""C++ sources of the SenseGlove C-ABI shim (``sg_shim.h``, ``sg_shim.cpp``, ``build.sh``).

Not Python: this file only makes the folder a package so the sources ship with the distribution as package
data, for building ``libsg_shim.so`` on a rig that has the SenseGlove SDK (see ``build.sh``).
"""
