"""The one exception of contibot_bag, and how its messages are kept to one line."""
from __future__ import annotations


class BagError(Exception):
    """A bag that cannot be read: missing, empty, damaged, inconsistent, or foreign.

    The message is one line (what is wrong, and where)."""


def one_line(exc: BaseException | str) -> str:
    """An error message on one line (YAML and decoder errors span several)."""
    return " ".join(str(exc).split())


RECOVER_HINT = "python -m contibot_bag.bag_cli recover keeps its intact chunks"
