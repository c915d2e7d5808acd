"""What every package of the project shares, below all of them: the one atomic file
writer (``common.files``), the project's own error classes (``common.errors``), and the
one reader and writer of JSON configs (``common.schema``).

It imports nothing of the project: ``sim``, ``memory`` and ``team`` import it, so that
each writes its files the same way and each reports bad input the same way.
"""
