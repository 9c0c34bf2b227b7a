"""The shipped protocols, installed as package data of ``hcvstr.protocols``.

Each ``*.toml`` file here is one protocol (``hcvstr list``; format in ``docs/protocols.md``);
:mod:`hcvstr.protocol` reads them with :mod:`importlib.resources`.
"""
