"""Optional native build of the hot modules (mypyc), kept outside the source tree.

``compiled`` builds the modules of :data:`tools.native.compiled.COMPILED_MODULES` into the
interpreter's prefix and records each source's hash; ``loader`` (installed at interpreter
start by a ``.pth`` file the build writes) imports them only while every recorded source is
unchanged. The interpreted source stays the reference: an edited source is always the one
imported, and ``BRAKE_INTERPRETED=1`` turns the compiled modules off.
"""
