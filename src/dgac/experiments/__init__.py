"""Experiments: what dgac runs on top of the library, one subpackage per concern.

:mod:`.runs` (train, teach, evaluate, experts, play), :mod:`.demos` (packaging
demonstrations, the teacher registry), :mod:`.bench` (the benchmark grid) and
:mod:`.report` (``dgac report``). Imports flow runs -> demos, bench -> report.
"""
