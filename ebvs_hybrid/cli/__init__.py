"""The ``ebvs`` command line (:mod:`~ebvs_hybrid.cli.main`, the specification commands in
:mod:`~ebvs_hybrid.cli.specs`)."""
