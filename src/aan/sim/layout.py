"""Declared memory layouts: every packed row, scratch row and dynamics field by name and size.

A compiled kernel reads flat float64 arrays. Instead of numbering their slots by hand, a part
declares a :class:`Layout` once at import time; each :meth:`Layout.field` returns the field's
offset as a plain ``int``, which the part keeps as a module-level constant (numba folds it
like a literal)::

    SCRATCH = Layout("xu2023.scratch")
    W_C = SCRATCH.field("c", 2, doc="latched deformation amplitude per joint")
    W_TI = SCRATCH.field("t_start", 2, unit="s")
    ...
    SCRATCH.freeze()

A part that uses another part's kernel *includes* that part's layout, which returns the base
offset the included kernel is handed (:meth:`Layout.include`), so two parts can never collide.
The engine sizes each scratch row from the controller's declared layout (:attr:`size`); no part
writes a literal slot number.

This module also declares the layouts every robot and controller share:

* :data:`DYN` - the per-stage dynamics cache ``d`` a robot's dynamics kernel fills: M, C, G
  (always), the friction torque (robots that offer ``"friction"``; zero otherwise), and the
  planar kinematics at the state and at the reference (filled by the engine with the robot's
  kinematics kernel when the controller needs ``"kinematics"``);
* :data:`KIN` - what a robot's kinematics kernel writes: end point and Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Field:
    """One named field of a :class:`Layout`: ``offset`` and ``size`` in float64 entries."""

    name: str
    offset: int
    size: int
    unit: str = ""
    doc: str = ""

    @property
    def stop(self) -> int:
        return self.offset + self.size


class Layout:
    """An ordered set of named fields of a flat float64 row (see the module docstring).

    Offsets are assigned in declaration order; :meth:`freeze` ends the declaration, after
    which adding a field is an error (a kernel compiled against the layout would not see it).
    """

    def __init__(self, name: str):
        self.name = name
        self._fields: dict[str, Field] = {}
        self._size = 0
        self._frozen = False

    def __repr__(self):
        return f"Layout({self.name!r}, size={self._size}, fields={list(self._fields)})"

    def field(self, name: str, size: int = 1, *, unit: str = "", doc: str = "") -> int:
        """Declare a field of ``size`` entries; returns its offset."""
        if self._frozen:
            raise RuntimeError(f"layout {self.name} is frozen; declare {name!r} before freeze()")
        if name in self._fields:
            raise ValueError(f"layout {self.name} already has a field {name!r}")
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"layout {self.name}: field {name!r} needs an integer size >= 1, got {size!r}")
        f = Field(name, self._size, size, unit, doc)
        self._fields[name] = f
        self._size += size
        return f.offset

    def include(self, name: str, other: "Layout") -> int:
        """Reserve room for ``other`` (a frozen layout of a part whose kernel this part calls); returns
        the base offset to hand that kernel."""
        if not other._frozen:
            raise RuntimeError(f"layout {other.name} must be frozen before {self.name} includes it")
        if other.size == 0:
            return self._size
        return self.field(name, other.size, doc=f"room for {other.name}")

    def freeze(self) -> "Layout":
        self._frozen = True
        return self

    @property
    def size(self) -> int:
        return self._size

    @property
    def fields(self) -> tuple[Field, ...]:
        return tuple(self._fields.values())

    def __getitem__(self, name: str) -> Field:
        try:
            return self._fields[name]
        except KeyError:
            raise KeyError(f"layout {self.name} has no field {name!r}; fields: {list(self._fields)}") from None

    def names(self) -> tuple[str, ...]:
        """One name per entry (``"tau_h1"``, ``"tau_h2"`` for a field ``tau_h`` of size 2)."""
        out = []
        for f in self._fields.values():
            out += [f.name] if f.size == 1 else [f"{f.name}{j + 1}" for j in range(f.size)]
        return tuple(out)

    def table(self) -> str:
        """The layout as a markdown table (for docs)."""
        rows = [f"| `{f.name}` | {f.offset}–{f.stop - 1} | {f.unit} | {f.doc} |" for f in self._fields.values()]
        return "\n".join([f"`{self.name}` ({self.size} entries)", "", "| field | entries | unit | meaning |",
                          "|---|---|---|---|", *rows])


#: An empty layout (a part that needs no scratch).
NONE = Layout("none").freeze()

# ---------------------------------------------------------------------------------------------
# Planar kinematics of a 2-DOF chain, written by a robot's kinematics kernel kin(p, q1, q2, out, o)
# ---------------------------------------------------------------------------------------------
KIN = Layout("kinematics")
K_PX = KIN.field("px", unit="m", doc="end point x (the robot's own frame)")
K_PY = KIN.field("py", unit="m", doc="end point y")
K_J11 = KIN.field("J11", unit="m/rad", doc="∂px/∂q1")
K_J12 = KIN.field("J12", unit="m/rad", doc="∂px/∂q2")
K_J21 = KIN.field("J21", unit="m/rad", doc="∂py/∂q1")
K_J22 = KIN.field("J22", unit="m/rad", doc="∂py/∂q2")
N_KIN = KIN.freeze().size

# ---------------------------------------------------------------------------------------------
# The per-stage dynamics cache d (one per RK4 stage, shared by plant and controller)
# ---------------------------------------------------------------------------------------------
DYN = Layout("dynamics")
D_M11 = DYN.field("M11", unit="kg m^2", doc="mass matrix M(q)")
D_M12 = DYN.field("M12", unit="kg m^2", doc="M12 = M21")
D_M22 = DYN.field("M22", unit="kg m^2")
D_C11 = DYN.field("C11", unit="N m s", doc="Coriolis matrix C(q, q̇), with Ṁ − 2C skew")
D_C12 = DYN.field("C12", unit="N m s")
D_C21 = DYN.field("C21", unit="N m s")
D_C22 = DYN.field("C22", unit="N m s")
D_G1 = DYN.field("G1", unit="N m", doc="gravity torque G(q)")
D_G2 = DYN.field("G2", unit="N m")
D_F1 = DYN.field("F1", unit="N m", doc="joint friction torque f(q̇) (robots offering 'friction'; else 0)")
D_F2 = DYN.field("F2", unit="N m")
D_KIN = DYN.include("kin", KIN)          # kinematics at the state q (controllers needing 'kinematics')
D_KIN_REF = DYN.include("kin_ref", KIN)  # kinematics at the reference q_d
N_DYN = DYN.freeze().size
#: entries a robot's dynamics kernel writes at most (M, C, G, friction); the rest is the engine's
N_DYN_ROBOT = D_F2 + 1

#: What a robot can offer and a controller can need (see :class:`aan.sim.components.Robot`):
#: ``"dynamics"`` (M, C, G: every robot), ``"friction"`` (d[D_F1:D_F2+1]; a law that compensates
#: friction reads zeros on a robot without it), ``"kinematics"`` (planar end point and Jacobian).
CAPABILITIES = ("dynamics", "friction", "kinematics")
