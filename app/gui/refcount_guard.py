"""Work around a reference-counting bug of PySide6 6.12.0 on Python 3.11.

In that combination every call of a C++ method that returns void (`QLabel.setText`,
`QGraphicsPolygonItem.setPolygon`, ...) gives back `None` without taking a reference to it, so
each call lowers None's reference count by one. A form that redraws at screen rate makes a few
thousand such calls a second and the interpreter aborts within seconds ("Fatal Python error:
none_dealloc: deallocating None"). Python 3.12+ makes None, True and False immortal (PEP 683),
and there this module does nothing. On 3.11 it adds a huge number of references to those
singletons once, which keeps them alive for any realistic run (2**40 calls). It changes no
behaviour: nothing can observe a reference count that never reaches zero.
"""

from __future__ import annotations

import ctypes
import sys

_DONE = False
HEADROOM = 1 << 40


def guard_singletons() -> None:
    global _DONE
    if _DONE or sys.version_info >= (3, 12) or sys.implementation.name != "cpython":
        _DONE = True
        return
    for obj in (None, True, False):
        ctypes.c_ssize_t.from_address(id(obj)).value += HEADROOM
    _DONE = True


guard_singletons()
