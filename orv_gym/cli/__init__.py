"""The command lines: ``orv-simulate`` (:mod:`.simulate`), ``orv-train`` (:mod:`.train`) and ``orv-evaluate``
(:mod:`.evaluate`).

Each module only parses arguments and calls the library (:mod:`orv_gym.simulation`,
:mod:`orv_gym.training`, :mod:`orv_gym.evaluation`); ``train.py`` and
``evaluate.py`` at the top of a checkout call the same ``main``.
"""
