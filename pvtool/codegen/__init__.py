"""Compiled CasADi code: the C compiler run as a child of pvtool (:mod:`.compiler`), the
on-disk cache of compiled libraries and its integrity rule (:mod:`.cache`), compiling and
loading a CasADi function (:mod:`.compile`), and compiled libraries handed to worker
processes without their graph (:mod:`.prebuilt`). It sits below the simulation engine
and identification, which both compile their functions through it."""
