"""Typed settings, by job: :mod:`~vt_offboard.settings.base` (what every group shares),
one module per group (:mod:`~vt_offboard.settings.law`, :mod:`~vt_offboard.settings.flight`,
:mod:`~vt_offboard.settings.limits`, :mod:`~vt_offboard.settings.link`,
:mod:`~vt_offboard.settings.trajectory`), :mod:`~vt_offboard.settings.commands` (each command's
own groups and its composite), :mod:`~vt_offboard.settings.sources` (the command line and TOML
generated and read) and :mod:`~vt_offboard.settings.build` (the controller and the reference the
settings describe). :mod:`vt_offboard.config` re-exports them all: import from there.

This package's ``__init__`` imports nothing, so importing one of its modules loads only what
that module needs.
"""
