"""CasADi expressions compiled to C and run on many columns at once: the scalar backends
(:mod:`.ops`), the C source of the loops (:mod:`.c_source`) and the compiler, column loop and
numpy virtual machine (:mod:`.runtime`). Used by the servo layer (the compiled VVS step) and
the engines (their kernels)."""
