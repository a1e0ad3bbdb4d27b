"""The application layer: the commands, what each one runs, its checks and its reports.

The library (``vehicle``, ``scenario``, ``control``, ``sim``, ``rl``) never imports it
(``tests/test_architecture.py`` holds that).
"""
