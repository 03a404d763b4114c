"""The crane application on top of the generic master: scenarios, summaries, figures, CLI.

It knows the crane system (the four blocks of ``crane_cosim.fmus`` wired as in
the paper): it builds its scenarios (:mod:`.scenario`), rates a transport
(:mod:`.summary`, :mod:`.outcome`), draws its figures (:mod:`.plots`), reads
layout files (:mod:`.layout_file`, :mod:`.families`), runs sweeps
(:mod:`.sweep`, :mod:`.warm`) and cross-checks against other masters
(:mod:`.crosscheck`). :mod:`.run` plugs it into the generic run of
:mod:`crane_cosim.master.run` as a :class:`~crane_cosim.master.run.RunProfile`;
:mod:`.cli` is the ``crane-cosim`` command line.
"""
