"""Force modifiers that act on the velocity after each substep: `axis_scale` and `cut_forces`.

Both work on the generalised force that selected external forces put into the system during the
substep that just ran, tau = sum_i J_i^T F_i (J_i: translational Jacobian of the character body at
the contact point or at the body's centre of mass for xfrc_applied, F_i: the force on that body,
world frame). The velocity change it caused is dq = M^-1 tau dt (mj_solveM with the factorisation
of that same step), and the modifier takes back all or part of it. Unlike cancelling a contact with
an opposite xfrc_applied (the solver answers with more contact force), this edits the outcome. It
is exact but for the integrator: implicitfast divides by M - dt*D (implicit damping), not M
(measured: a push removed along y leaves 1 % of its effect).

Model side: `add_hold_welds` adds, per character body, an inactive weld body -> world that
`cut_forces` mode "hold" switches on with the body's pose at that moment as the target.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np

from gambol.sim.modifiers_base import (
    HOLD_EQ_PREFIX,
    WELD_IDENTITY,
    WELD_SOLIMP,
    ModifierError,
    Poses,
    log_blend,
    quat_conj,
    short_repr,
)

HOLD_TIMECONST = 0.01  # s, the hold weld while the window is open
RELEASE_TIMECONST = 0.3  # s, the hold weld at the end of its release ramp
DEFAULT_RELEASE = 0.1  # s over which a hold is released before the weld goes off
AXES = {"x": 0, "y": 1, "z": 2}


def add_hold_welds(spec: mujoco.MjSpec, bodies: Iterable[str]) -> None:
    """One inactive weld (body -> world) per body, named gambol_hold:<body>."""
    for name in bodies:
        eq_name = HOLD_EQ_PREFIX + name
        if spec.equality(eq_name) is not None:
            continue
        eq = spec.add_equality(name=eq_name, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                               name1=name, active=False, solref=[HOLD_TIMECONST, 1.0],
                               solimp=list(WELD_SOLIMP))
        eq.data = np.array(WELD_IDENTITY)


class ContactForces:
    """Per-substep helper: the forces of the step that just ran, as generalised forces."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, character: set[int]):
        self.model, self.data = model, data
        self.character = np.zeros(model.nbody, dtype=bool)
        self.character[list(character)] = True
        # Static = welded to the world (floor, walls, a rim): the support, not an "impact".
        self.static = np.asarray(model.body_weldid) == 0
        self.f6 = np.zeros(6)
        self.jacp = np.zeros((3, model.nv))

    def geom_classes(self, others: np.ndarray, chars: np.ndarray | None = None) -> np.ndarray:
        """Per geom: 1 = a character geom we look at, 2 = a non-character geom we look at, 0 = neither.
        others / chars: boolean masks over bodies. Precomputed once per setting, so the per-step
        filter is one table lookup (the feet on the floor cost next to nothing when only props
        matter)."""
        cls = np.zeros(self.model.nbody, dtype=np.int8)
        cls[self.character if chars is None else (self.character & chars)] = 1
        cls[~self.character & others] = 2
        return cls[np.asarray(self.model.geom_bodyid)]

    def contacts(self, gcls: np.ndarray) -> list[tuple[int, int, int, np.ndarray]]:
        """[(contact index, character body, other body, force on the character body, world)] for the
        contacts of the last step between a class-1 and a class-2 geom (see geom_classes)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return []
        geoms = d.contact.geom[:n]
        # A plain-Python scan of the (few) class pairs is faster here than more numpy calls.
        c = gcls.take(geoms)
        rows = [i for i, (a, b) in enumerate(c.tolist()) if a * b == 2]
        if not rows:
            return []
        m = self.model
        out = []
        for i in rows:
            if d.contact.efc_address[i] < 0:  # excluded by margin/gap: no force
                continue
            mujoco.mj_contactForce(m, d, int(i), self.f6)
            force = d.contact.frame[i].reshape(3, 3).T @ self.f6[:3]  # world, exerted by geom[0] on geom[1]
            b0, b1 = int(m.geom_bodyid[geoms[i, 0]]), int(m.geom_bodyid[geoms[i, 1]])
            if c[i, 1] == 1:
                out.append((int(i), b1, b0, force))
            else:
                out.append((int(i), b0, b1, -force))
        return out

    def body_mask(self, ids) -> np.ndarray:
        mask = np.zeros(self.model.nbody, dtype=bool)
        mask[list(ids)] = True
        return mask

    def add_point_force(self, tau: np.ndarray, body: int, point: np.ndarray, force: np.ndarray) -> None:
        mujoco.mj_jac(self.model, self.data, self.jacp, None, point, body)
        tau += self.jacp.T @ force

    def held_response(self, tau: np.ndarray, dofs: np.ndarray) -> np.ndarray:
        """Correction to qvel that turns the response to tau into the response with `dofs` held:
        dq' = dq - Minv[:, r] (Minv[r, r])^-1 dq[r], so dq'[r] = 0 (r = dofs)."""
        nv = self.model.nv
        rhs = np.zeros((dofs.size + 1, nv))
        rhs[np.arange(dofs.size), dofs] = 1.0
        rhs[-1] = tau
        out = np.zeros_like(rhs)
        mujoco.mj_solveM(self.model, self.data, out, rhs)
        cols = out[:-1]  # rows of Minv for the held dofs (Minv is symmetric)
        dq = out[-1] * self.model.opt.timestep
        lam = np.linalg.solve(cols[:, dofs], dq[dofs])
        return -(cols.T @ lam)

    def velocity_change(self, tau: np.ndarray) -> np.ndarray:
        """dq = M^-1 tau dt with the mass matrix factor of the step that just ran."""
        out = np.zeros((1, self.model.nv))
        mujoco.mj_solveM(self.model, self.data, out, tau.reshape(1, -1))
        return out[0] * self.model.opt.timestep


class AxisScale:
    """Scale the external forces on a body (and, by default, its subtree) along chosen world axes.

    "External forces" = xfrc_applied on those bodies (pushes) and contacts between them and
    anything that is not the character; contacts with static bodies (the ground) only if asked
    (`ground: true`), since scaling the support would make a body sink through the floor.
    After every substep, (1 - scale) * P F of each such force is taken back by removing
    M^-1 J^T (1 - scale) P F dt from qvel, P the projector on the chosen axes.
    """

    def __init__(self, helper: ContactForces, parents: np.ndarray):
        self.h = helper
        self.parents = parents
        self.entries: dict[int, dict] = {}  # body -> settings
        self.proj: dict[int, np.ndarray] = {}  # affected body -> removed fraction projector
        self.ground_for: set[int] = set()
        self.applied_for: set[int] = set()
        self.contact_for: set[int] = set()
        self.gcls = np.zeros(helper.model.ngeom, dtype=np.int8)
        self.applied_idx = np.zeros(0, dtype=int)

    @staticmethod
    def projector(axes) -> tuple[np.ndarray, list]:
        if isinstance(axes, str):
            letters = axes.lower()
            if not letters or any(c not in AXES for c in letters):
                raise ModifierError(f"axis_scale: args.axes {short_repr(axes)} must be a subset of 'xyz' or a vector")
            p = np.zeros((3, 3))
            for c in set(letters):
                p[AXES[c], AXES[c]] = 1.0
            return p, sorted(set(letters))
        v = np.asarray(axes, float)
        v = v / np.linalg.norm(v)
        return np.outer(v, v), [float(x) for x in v]

    def set(self, body: int, axes, scale: float, subtree: bool, sources: list[str]) -> dict:
        p, shown = self.projector(axes)
        if scale >= 1.0:
            self.entries.pop(body, None)
        else:
            self.entries[body] = {"p": p, "scale": scale, "subtree": subtree, "sources": sources,
                                  "axes": shown}
        self._rebuild()
        return {"axes": shown, "scale": scale, "subtree": subtree, "sources": sources}

    def clear(self) -> None:
        self.entries.clear()
        self._rebuild()

    def remove(self, body: int) -> None:
        self.entries.pop(body, None)
        self._rebuild()

    def _rebuild(self) -> None:
        """Per affected body, the setting of its nearest ancestor-or-self entry."""
        self.proj.clear()
        self.ground_for.clear()
        self.applied_for.clear()
        self.contact_for.clear()
        for b in range(self.h.model.nbody):
            a = b
            while a > 0 and not (a in self.entries and (a == b or self.entries[a]["subtree"])):
                a = int(self.parents[a])
            if a <= 0:
                continue
            e = self.entries[a]
            self.proj[b] = (1.0 - e["scale"]) * e["p"]
            if "applied" in e["sources"]:
                self.applied_for.add(b)
            if "contacts" in e["sources"]:
                self.contact_for.add(b)
            if "ground" in e["sources"]:
                self.ground_for.add(b)
        h = self.h
        # Which other bodies matter: props if any entry takes contacts, static ones if any takes ground.
        others = np.zeros(h.model.nbody, dtype=bool)
        if self.contact_for:
            others |= ~h.static
        if self.ground_for:
            others |= h.static
        self.gcls = h.geom_classes(others, h.body_mask(self.contact_for | self.ground_for))
        self.applied_idx = np.array(sorted(self.applied_for), dtype=int)

    def active(self) -> bool:
        return bool(self.entries)

    def after_substep(self) -> None:
        h, d = self.h, self.data
        tau = None
        if self.applied_idx.size and d.xfrc_applied.any():  # fast path: nobody is being pushed
            pushed = self.applied_idx[np.flatnonzero(d.xfrc_applied[self.applied_idx, :3].any(axis=1))]
            for b in pushed:
                if tau is None:
                    tau = np.zeros(h.model.nv)
                h.add_point_force(tau, int(b), d.xipos[b], self.proj[int(b)] @ d.xfrc_applied[b, :3])
        if self.contact_for or self.ground_for:
            for i, b, other, force in h.contacts(self.gcls):
                if b not in self.proj:
                    continue
                if h.static[other] and b not in self.ground_for:
                    continue
                if not h.static[other] and b not in self.contact_for:
                    continue
                if tau is None:
                    tau = np.zeros(h.model.nv)
                h.add_point_force(tau, b, d.contact.pos[i], self.proj[b] @ force)
        if tau is not None:
            d.qvel[:] -= h.velocity_change(tau)

    @property
    def data(self) -> mujoco.MjData:
        return self.h.data

    def settings(self) -> list[dict]:
        return [{"body": self.h.model.body(b).name, "axes": e["axes"], "scale": e["scale"],
                 "subtree": e["subtree"], "sources": list(e["sources"])} for b, e in self.entries.items()]


class CutForces:
    """Eliminate the forces of impacts on a body for a while (paper section 4, figure 3).

    Impacting contacts = contacts between any character body and the `by` body, or, without `by`,
    any body that is neither the character nor static (props, other characters).
    mode "impulse": after each substep of the window, the velocity change of the body's own DoFs
      (for the root: its free joint) caused by those contacts is removed; the other joints keep
      theirs, so the limbs still react. Forces the joints pass on later are not touched.
    mode "hold" (default): the body is held in place by a weld to the world at the pose it had
      when the window opened: nothing moves it during the window, including what the joints pass
      on from the hit upper body, which reacts as a chain fixed there (so it shows the hit more);
      the step that brought the hit (before the weld was on) is given that same held outcome. The
      weld is released over `release` seconds.
    """

    def __init__(self, helper: ContactForces, poses: Poses, emit):
        self.h = helper
        self.poses = poses
        self.emit = emit
        m = helper.model
        self.hold_eq: dict[int, int] = {}
        for e in range(m.neq):
            name = m.equality(e).name
            # several characters: `red/gambol_hold:Pelvis` (docs/multi.md)
            if name.startswith(HOLD_EQ_PREFIX) or name.split("/", 1)[-1].startswith(HOLD_EQ_PREFIX):
                self.hold_eq[int(m.eq_obj1id[e])] = e
        self.entries: dict[int, dict] = {}
        self._gcls: np.ndarray | None = None
        self._gcls_key: tuple | None = None
        self._watching: list | None = None  # cached (body, entry) that look at contacts; None = stale

    @property
    def data(self) -> mujoco.MjData:
        return self.h.data

    def set(self, body: int, duration: float, mode: str, by: int | None, min_force: float,
            armed: bool, release: float) -> dict:
        m = self.h.model
        if mode == "hold" and body not in self.hold_eq:
            raise ModifierError(f"cut_forces: mode 'hold' is not available for body {m.body(body).name!r} "
                                "(no hold weld compiled for it; use mode 'impulse')")
        self._end(body, quiet=True)
        dofs = np.arange(m.body_dofadr[body], m.body_dofadr[body] + m.body_dofnum[body])
        if dofs.size == 0:
            raise ModifierError(f"cut_forces: body {m.body(body).name!r} has no degrees of freedom of its own")
        entry = {"duration": duration, "mode": mode, "by": by, "min_force": min_force, "dofs": dofs,
                 "release": release, "phase": "armed" if armed else "active", "t0": float(self.data.time)}
        self.entries[body] = entry
        self._watching = None
        if not armed:
            self._open(body, entry)
        return self._public(body, entry)

    def clear(self) -> None:
        for body in list(self.entries):
            self._end(body, quiet=True)

    def active(self) -> bool:
        return bool(self.entries)

    def _public(self, body: int, e: dict) -> dict:
        m = self.h.model
        out = {"body": m.body(body).name, "duration": e["duration"], "mode": e["mode"], "phase": e["phase"]}
        if e["by"] is not None:
            out["by"] = m.body(e["by"]).name
            out["min_force"] = e["min_force"]
        return out

    def _open(self, body: int, e: dict) -> None:
        e["phase"] = "active"
        self._watching = None
        e["t0"] = float(self.data.time)
        if e["mode"] == "hold":
            eq = self.hold_eq[body]
            self.poses.update(self.data)
            pos, quat = self.poses.pos(body), self.poses.quat(body)
            m = self.h.model
            data = np.array(WELD_IDENTITY)
            data[0:3] = pos  # point in body2 (world) frame: where the body's origin is now
            data[3:6] = 0.0  # point in body1 frame: the body's origin
            data[6:10] = quat_conj(quat)  # body1 * rel = world
            m.eq_data[eq] = data
            m.eq_solref[eq, 0] = max(HOLD_TIMECONST, 2.0 * float(m.opt.timestep))
            self.data.eq_active[eq] = 1

    def _end(self, body: int, quiet: bool = False) -> None:
        e = self.entries.pop(body, None)
        self._watching = None
        if e is None:
            return
        eq = self.hold_eq.get(body)
        if eq is not None and e["mode"] == "hold":
            self.data.eq_active[eq] = 0
            self.h.model.eq_solref[eq, 0] = HOLD_TIMECONST
        if not quiet:
            self.emit("physics", op="cut_forces", body=self.h.model.body(body).name, phase="ended")

    def before_substep(self) -> None:
        t = float(self.data.time)
        m = self.h.model
        for body, e in list(self.entries.items()):
            if e["phase"] == "armed":
                continue
            age = t - e["t0"]
            if age >= e["duration"] + (e["release"] if e["mode"] == "hold" else 0.0):
                self._end(body)
            elif e["mode"] == "hold" and age >= e["duration"]:
                if e["phase"] != "releasing":
                    e["phase"] = "releasing"
                x = (age - e["duration"]) / e["release"] if e["release"] > 0 else 1.0
                m.eq_solref[self.hold_eq[body], 0] = log_blend(HOLD_TIMECONST, RELEASE_TIMECONST, x)

    def after_substep(self) -> None:
        h = self.h
        # Only armed entries (waiting for the hit) and impulse-mode entries look at contacts; an open
        # hold is the weld's job.
        if self._watching is None:
            self._refresh()
        watching = self._watching
        if not watching:
            return
        tau: dict[int, np.ndarray] = {}
        triggered: list[tuple[int, float, str]] = []
        for i, b, other, force in h.contacts(self._gcls):
            for body, e in watching:
                if e["by"] is not None:
                    if other != e["by"]:
                        continue
                elif h.static[other]:
                    continue
                if e["phase"] == "armed":
                    normal = float(h.f6[0])  # normal force of this contact (contact frame)
                    if normal >= e["min_force"]:
                        triggered.append((body, normal, h.model.body(other).name))
                        self._open(body, e)
                    else:
                        continue
                if body not in tau:
                    tau[body] = np.zeros(h.model.nv)
                h.add_point_force(tau[body], b, self.data.contact.pos[i], force)
        just_opened = {body for body, _, _ in triggered}
        for body, t in tau.items():
            e = self.entries[body]
            if e["mode"] == "impulse":
                dq = h.velocity_change(t)
                self.data.qvel[e["dofs"]] -= dq[e["dofs"]]
            elif body in just_opened:
                # The hold weld was not on during the step that brought the hit: give that step the
                # outcome it would have had with the body held (its DoFs unmoved by the contact,
                # the rest responding as a chain fixed there). Later steps are the weld's job.
                self.data.qvel[:] += h.held_response(t, e["dofs"])
        for body, force, other in triggered:
            self.emit("physics", op="cut_forces", body=h.model.body(body).name, phase="triggered",
                      by=other, force=round(force, 2))

    def _refresh(self) -> None:
        """Which entries look at contacts, and the geom table for the bodies they count as impacting."""
        h = self.h
        self._watching = [(body, e) for body, e in self.entries.items()
                          if e["phase"] == "armed" or e["mode"] == "impulse"]
        key = tuple(e["by"] for _, e in self._watching)
        if key != self._gcls_key:
            others = np.zeros(h.model.nbody, dtype=bool)
            for by in key:
                if by is not None:
                    others[by] = True
                else:
                    others |= ~h.static
            self._gcls, self._gcls_key = h.geom_classes(others), key

    def settings(self) -> list[dict]:
        return [self._public(b, e) for b, e in self.entries.items()]
