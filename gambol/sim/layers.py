"""Layer arbitration and target blending (paper section 6), vectorised over joints.

Per joint the highest layer with live (unexpired, unreleased) targets wins; when none drives a joint it holds
its last applied target with the hold gains. Whenever the winner of a joint changes, or its winning layer sends
different values, the applied target (and gains, feed-forward) blend linearly from the currently applied
values to the new ones over the blend time of that change: the target's own `blend`, or `handback` seconds
when a layer lapses or releases a joint (a release may carry its own blend).

Hot standby (`standby=True`): every layer gets a second row, for a replica controller (launch key `standby: 1`)
that runs beside the primary and sends the same kind of targets. Per joint the layer's *preferred* row wins over
its other row; the primary starts preferred. When every joint of the preferred row has lapsed or been released
while the other row still drives some, the other row becomes preferred (a failover, reported by
``take_failovers``): the standby's targets take over with no gap beyond the primary's expiry. It stays preferred
when the primary comes back (no switch back mid-recovery: the returning replica is the new standby).
``owner`` is always the public layer index; rows are internal.

Cost matters (this runs every control tick): renewing identical targets only moves their expiry; new values
from the layer that already owns the joints skip the arbitration; blending math runs only while a blend is on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import simtick

HOLD = -1
SYNCED = 2      # update()'s "changed" when the C fast path also wrote the bound ctrl (gains untouched)
FAILOVER_BLEND = 0.05   # s
STANDBY_AFTER = 0.03    # s of silence from the preferred row that hands a layer to its live standby row
_FULL = slice(None)     # the indexer of a full row of joints in order (identity-checked)


@dataclass
class Applied:
    """What the PD actuators get, per joint."""

    q: np.ndarray
    ks: np.ndarray      # final stiffness N m/rad (ks_joint * ks_global * ks_pose)
    kd: np.ndarray      # final damping N m s/rad
    tau: np.ndarray     # feed-forward N m

    def copy(self) -> Applied:
        return Applied(self.q.copy(), self.ks.copy(), self.kd.copy(), self.tau.copy())


class LayerStack:
    def __init__(self, layers: tuple[str, ...], n: int, *, ks_joint: np.ndarray, kd_joint: np.ndarray,
                 ks_global: float, kd_scaling: str, hold_gain: float, hold_damping: float, handback: float,
                 q0: np.ndarray, standby: bool = False, standby_after: float = STANDBY_AFTER,
                 fast: bool = False):
        """``fast``: the streaming fast path in C (gambol/sim/_simtick.c's Rows) when it is built; the Python
        path is the reference it matches bit for bit (tests/test_simtick.py)."""
        self.layers = layers
        self.n = n
        nl = len(layers)
        L = 2 * nl if standby else nl      # rows: one per layer, then one standby row per layer
        self.rows = L
        self.standby = bool(standby)
        self.row_layer = np.arange(L) % nl                   # row -> public layer
        # arbitration order, lowest first: each layer's other row just below its preferred one
        self.order = np.array([r for i in range(nl) for r in ((i + nl, i) if standby else (i,))])
        self._failovers: list[tuple[int, int, int]] = []     # (layer, from row, to row)
        self._has_driven = np.zeros(L, dtype=bool)          # a row that never drove cannot fail over
        # Failover on silence: a preferred row not heard for `standby_after` s while its other row was heard
        # within that time hands over at once, not an expiry later (a killed primary costs 0.03 s, not 0.1 s).
        # It must exceed the replicas' send period (reactive controllers send every State).
        self.standby_after = float(standby_after)
        self._heard_at = np.full(L, -np.inf)
        self._next_silence_check = 0.0
        # A failover blends over this (not the handback time): the standby's targets are the same control law's
        # current output, the applied ones the dead replica's last (an expiry old); a long blend would only lag.
        self.failover_blend = FAILOVER_BLEND
        self.ks_joint = ks_joint.astype(float)
        self.kd_joint = kd_joint.astype(float)
        self.ks_global = float(ks_global)
        self.sqrt_kd = kd_scaling == "sqrt"
        self.handback = float(handback)
        self.hold_ks, hold_kd = self.final_gains(self.ks_joint, self.kd_joint, float(hold_gain))
        self.hold_kd = hold_kd * float(hold_damping)
        # per-layer targets, stored with their final gains
        self.q = np.zeros((L, n))
        self.ks = np.zeros((L, n))
        self.kd = np.zeros((L, n))
        self.tau = np.zeros((L, n))
        self.expire = np.full((L, n), np.inf)
        self.live = np.zeros((L, n), dtype=bool)
        self.pose_id = np.zeros((L, n), dtype=int)    # index into pose_names
        self.pose_names: list[str] = [""]
        self._pose_ids: dict[str, int] = {"": 0}
        self.owner = np.full(n, HOLD, dtype=int)             # public layer per joint (HOLD: none)
        self.row_owner = self.owner                           # the winning row (the same array without standby)
        hold = Applied(q0.astype(float).copy(), self.hold_ks.copy(), self.hold_kd.copy(), np.zeros(n))
        self.applied = hold
        self.src = hold.copy()
        self.goal = hold.copy()
        self.blend_t0 = np.zeros(n)
        self.blend_dur = np.zeros(n)
        self.blending = np.zeros(0, dtype=int)        # joints with a blend in progress
        self.next_expiry = np.inf
        # (row, joints, indexer, blend, gains unchanged, key) for targets with new values since the last update
        self._pending: list[tuple[int, np.ndarray, object, float, bool, tuple | None]] = []
        self._release_blend = np.full(n, np.nan)
        self._live_changed = False
        self._fingerprint: list[tuple | None] = [None] * L
        self.gains_dirty = True      # applied ks/kd/tau changed since the World last wrote them
        self._gain_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._ix_cache: dict[tuple, object] = {}
        # Memos of a streaming layer's repeated checks (each a pure function of state that changes rarely):
        # (row, key) -> _live_version when all its joints were live (only a release or a lapse clears a live
        # flag, and both bump the version); row -> (key, pose id) last written to pose_id (only set() writes it);
        # (row, key) -> the row_owner array that row owned all of key's joints in (_arbitrate makes a new array
        # whenever ownership changes, never edits it in place).
        self._live_version = 0
        self._all_live: dict[tuple, int] = {}
        self._pid_written: list[tuple | None] = [None] * L
        self._owned: dict[tuple, np.ndarray] = {}
        self._q_rows = list(self.q)          # row views, made once
        self._expire_rows = list(self.expire)
        # The streaming fast path (C): a row that streams full rows of angles with the gains, pose gain and pose
        # of its last targets skips the fingerprint and row writes in set() (one C call), and, when it owns
        # every joint and nothing blends, the arbitration in update() (one more). _fast[row] = (key, pose_gain,
        # pose, _live_version) while that holds; the row's fingerprint is then (key, its q row's bytes, None,
        # None, None, pose_gain, pose), built only when the Python path takes over again. _full_owner[row]: the
        # row_owner array in which the row owned every joint (a new array on every arbitration).
        self._rows_c = simtick.rows(self.q, self.expire, self.applied.q) if fast and not self.standby else None
        self._fast: list[tuple | None] = [None] * L
        self._full_owner: list[np.ndarray | None] = [None] * L

    # ------------------------------------------------------------------------------------------------
    def final_gains(self, ks_joint: np.ndarray, kd_joint: np.ndarray, pose_gain: float
                    ) -> tuple[np.ndarray, np.ndarray]:
        mult = self.ks_global * pose_gain
        ks = ks_joint * mult
        kd = kd_joint * np.sqrt(mult) if self.sqrt_kd else kd_joint.copy()
        return ks, kd

    def _pose_index(self, pose: str) -> int:
        pid = self._pose_ids.get(pose)
        if pid is None:
            self.pose_names.append(pose)
            pid = self._pose_ids[pose] = len(self.pose_names) - 1
        return pid

    def _final_gains_for(self, idx: np.ndarray, key: tuple | None, ks_joint: np.ndarray | None,
                         kd_joint: np.ndarray | None, pose_gain: float) -> tuple[np.ndarray, np.ndarray]:
        """The final ks, kd of targets for joints idx (NaN or None: the character's default), cached by key."""
        if ks_joint is None and kd_joint is None and key is not None:
            gk = (key, pose_gain)
            gains = self._gain_cache.get(gk)
            if gains is None:
                if len(self._gain_cache) > 256:
                    self._gain_cache.clear()
                gains = self.final_gains(self.ks_joint[idx], self.kd_joint[idx], pose_gain)
                self._gain_cache[gk] = gains
            return gains
        ksj = self.ks_joint[idx] if ks_joint is None else np.where(np.isnan(ks_joint), self.ks_joint[idx], ks_joint)
        kdj = self.kd_joint[idx] if kd_joint is None else np.where(np.isnan(kd_joint), self.kd_joint[idx], kd_joint)
        return self.final_gains(ksj, kdj, pose_gain)

    def set(self, layer: int, idx: np.ndarray, q: np.ndarray, ks_joint: np.ndarray | None,
            kd_joint: np.ndarray | None, tau: np.ndarray | None, pose_gain: float, blend: float,
            expire_at: float, pose: str, key: tuple | None = None, now: float | None = None) -> None:
        """Store targets for joints `idx` on `layer`. NaN ks/kd entries mean the character default.
        `key` identifies `idx` (e.g. the tuple of joint names) so repeated calls can be recognised.
        `now` (standby rows only): when they arrived, for the failover on silence."""
        f = self._fast[layer]
        if f is not None:
            if ks_joint is None and kd_joint is None and tau is None and blend <= 0.0 \
                    and f[3] == self._live_version and (f[0] is key or f[0] == key) and f[1] == pose_gain \
                    and f[2] == pose and not len(self.blending):
                if self._rows_c.set(layer, q, expire_at):     # new values (else a renewal: the expiry only)
                    self._pending.append((layer, idx, _FULL, blend, True, key))
                if expire_at < self.next_expiry:
                    self.next_expiry = expire_at
                return
            self._leave_fast(layer)
        if self.standby and now is not None:
            self._heard_at[layer] = now
        fp = (key, q.tobytes(), None if ks_joint is None else ks_joint.tobytes(),
              None if kd_joint is None else kd_joint.tobytes(), None if tau is None else tau.tobytes(),
              pose_gain, pose)
        ix = self._ix_cache.get(key) if key is not None else idx
        if ix is None:
            ix = self._indexer(idx, key)   # a slice when all joints in order: row writes are much cheaper
        mk = (layer, key)
        if key is not None and self._all_live.get(mk) == self._live_version:
            all_live = True
        else:
            live = self.live[layer, ix]
            all_live = np.count_nonzero(live) == live.size  # live.all(), without its Python wrapper (~1 us)
            if all_live and key is not None:
                if len(self._all_live) > 256:
                    self._all_live.clear()
                self._all_live[mk] = self._live_version
        if key is not None and fp == self._fingerprint[layer] and all_live:
            self._expire_rows[layer][ix] = expire_at    # a renewal: same values, later expiry
            if expire_at < self.next_expiry:
                self.next_expiry = expire_at
            return
        last = self._fingerprint[layer]
        same_gains = last is not None and key is not None and last[0] == key and last[2:] == fp[2:]
        self._fingerprint[layer] = fp if key is not None else None
        qrow = self._q_rows[layer]
        blending = len(self.blending)
        # the final gains are needed only when they may have changed or a blend is on (a stream of new angles
        # with the same gains skips them)
        if not same_gains or blending or not all_live:
            ks, kd = self._final_gains_for(idx, key, ks_joint, kd_joint, pose_gain)
        if not all_live:
            self._live_changed = True
            self.live[layer, ix] = True
            self._has_driven[layer] = True
        elif (not same_gains or blending) and np.array_equal(qrow[ix], q) \
                and np.array_equal(self.ks[layer][ix], ks) and np.array_equal(self.kd[layer][ix], kd) \
                and np.array_equal(self.tau[layer][ix], 0.0 if tau is None else tau):
            self.expire[layer, ix] = expire_at          # same values sent another way: still a renewal
            self.next_expiry = min(self.next_expiry, expire_at)
            return
        qrow[ix] = q
        if not same_gains:
            self.ks[layer][ix] = ks
            self.kd[layer][ix] = kd
            self.tau[layer][ix] = 0.0 if tau is None else tau
        self._expire_rows[layer][ix] = expire_at
        pid = self._pose_ids.get(pose)
        if pid is None:
            pid = self._pose_index(pose)
        if key is None or self._pid_written[layer] != (key, pid):
            self.pose_id[layer, ix] = pid
            self._pid_written[layer] = None if key is None else (key, pid)
        self._pending.append((layer, idx, ix, blend, same_gains, key))
        if expire_at < self.next_expiry:
            self.next_expiry = expire_at
        if self._rows_c is not None and ix is _FULL and key is not None and ks_joint is None \
                and kd_joint is None and tau is None:
            # the row now holds exactly q, all live, the default gains: later full rows can take the C path
            self._fast[layer] = (key, pose_gain, pose, self._live_version)

    def _leave_fast(self, layer: int) -> None:
        """Back to the Python path for this row: its fingerprint made explicit (see __init__)."""
        key, pose_gain, pose, _v = self._fast[layer]
        self._fingerprint[layer] = (key, self._q_rows[layer].tobytes(), None, None, None, pose_gain, pose)
        self._fast[layer] = None

    def _indexer(self, idx: np.ndarray, key: tuple | None):
        if key is None:
            return idx
        ix = self._ix_cache.get(key)
        if ix is None:
            ix = _FULL if len(idx) == self.n and np.array_equal(idx, np.arange(self.n)) else idx
            if len(self._ix_cache) > 256:
                self._ix_cache.clear()
            self._ix_cache[key] = ix
        return ix

    def release(self, layer: int, idx: np.ndarray, blend: float) -> None:
        was = self.live[layer, idx]
        if not was.any():
            return
        gone = idx[was]
        self.live[layer, gone] = False
        self._live_version += 1
        self.expire[layer, gone] = np.inf
        self._release_blend[gone] = blend if blend > 0 else self.handback
        self._live_changed = True
        self._fingerprint[layer] = None
        self._fast[layer] = None

    # ------------------------------------------------------------------------------------------------
    def update(self, now: float) -> tuple[bool, dict[int, np.ndarray]]:
        """Arbitrate and blend at time `now`. Returns (applied values changed, {layer: joints that lapsed});
        "changed" is SYNCED (truthy) when the C fast path also wrote the bound ctrl and no gain changed."""
        p = self._pending
        if len(p) == 1 and self._rows_c is not None and now < self.next_expiry and not self._live_changed \
                and not len(self.blending):
            e = p[0]
            layer = e[0]
            if e[2] is _FULL and e[4] and e[3] <= 0 and self._full_owner[layer] is self.row_owner:
                # the one pending row owns every joint, nothing is due, nothing blends: the Python path below
                # would copy the row into the applied angles (and the World into ctrl), nothing else
                synced = self._rows_c.apply(layer)
                p.clear()
                return (SYNCED if synced else True), {}
        lapsed: dict[int, np.ndarray] = {}
        if self.standby and self._silent(now):
            self._live_changed = True          # _arbitrate swaps the rows
        if now >= self.next_expiry:
            soonest = float(np.minimum.reduce(self.expire, axis=None))
            if soonest > now:
                # nothing is due (a stream renews every tick): the smallest expiry of all is the next moment to
                # look again (a lower bound of the live ones', so never too late; the same as theirs, since only
                # live targets carry a finite expiry)
                self.next_expiry = soonest
        if now >= self.next_expiry:
            dead = self.live & (self.expire <= now)
            if dead.any():
                for layer in np.nonzero(dead.any(axis=1))[0]:
                    joints = np.nonzero(dead[layer])[0]
                    lapsed[int(layer)] = joints
                    rel = self._release_blend[joints]
                    self._release_blend[joints] = np.where(np.isnan(rel), self.handback, rel)
                    self._fingerprint[int(layer)] = None
                    self._fast[int(layer)] = None
                self.live &= ~dead
                self._live_version += 1
                self.expire[dead] = np.inf
                self._live_changed = True
            finite = self.expire[self.live]
            self.next_expiry = float(finite.min()) if finite.size else np.inf
        if not self._pending and not self._live_changed and not len(self.blending):
            return False, lapsed

        if self._live_changed:
            self._arbitrate(now)
        else:
            owner = self.row_owner
            for layer, idx, ix, blend, same_gains, key in self._pending:
                mk = (layer, key)
                if key is not None and self._owned.get(mk) is owner:
                    full = True
                else:
                    mine = owner[ix] == layer
                    full = np.count_nonzero(mine) == mine.size
                    if full and key is not None:
                        if len(self._owned) > 256:
                            self._owned.clear()
                        self._owned[mk] = owner
                if full and ix is _FULL:
                    self._full_owner[layer] = owner
                sel = ix if full else idx[mine]
                if not full and not len(sel):
                    continue
                if blend <= 0 and not len(self.blending):
                    # the layer already drives these joints and nothing blends: apply at once
                    ap = self.applied
                    ap.q[sel] = self._q_rows[layer][sel]
                    if not same_gains:
                        ap.ks[sel] = self.ks[layer][sel]
                        ap.kd[sel] = self.kd[layer][sel]
                        ap.tau[sel] = self.tau[layer][sel]
                        self.gains_dirty = True
                else:
                    self.gains_dirty = True
                    j = idx if full else sel
                    # A layer streaming new values into a blend already under way retargets it (same start,
                    # same end): restarting it every tick would freeze the joints until the stream stops.
                    going = np.isin(j, self.blending)
                    if going.any():
                        r = j[going]
                        self.goal.q[r] = self.q[layer][r]
                        self.goal.ks[r] = self.ks[layer][r]
                        self.goal.kd[r] = self.kd[layer][r]
                        self.goal.tau[r] = self.tau[layer][r]
                    if not going.all():
                        rest = j[~going]
                        self._restart(rest, np.full(len(rest), blend), now)
        self._pending.clear()
        if len(self.blending):
            self._blend(now)
        return True, lapsed

    def _silent(self, now: float) -> bool:
        """A pair whose preferred row (that drove) went silent while its other row, live, is still heard."""
        order, heard, after = self.order, self._heard_at, self.standby_after
        for k in range(0, len(order), 2):
            other, pref = order[k], order[k + 1]
            if self._has_driven[pref] and now - heard[pref] > after >= now - heard[other] \
                    and self.live[other].any():
                return True
        return False

    def _failover(self, now: float) -> None:
        """A layer whose preferred row drives nothing any more, or went silent, while its other row drives
        something and is heard: the other row becomes preferred (sticky: it keeps the lead when the first comes
        back, which makes it the standby)."""
        order, live, heard, after = self.order, self.live, self._heard_at, self.standby_after
        for k in range(0, len(order), 2):
            other, pref = order[k], order[k + 1]
            # (a standby that starts sending before its primary does not take the lead: the primary never drove)
            if not self._has_driven[pref] or not live[other].any():
                continue
            if not live[pref].any() or now - heard[pref] > after >= now - heard[other]:
                order[k], order[k + 1] = pref, other
                self._failovers.append((int(self.row_layer[pref]), int(pref), int(other)))

    def take_failovers(self) -> list[tuple[int, int, int]]:
        out, self._failovers = self._failovers, []
        return out

    def _arbitrate(self, now: float) -> None:
        L = self.rows
        failed_over = None
        if self.standby:
            n_before = len(self._failovers)
            self._failover(now)
            if len(self._failovers) > n_before:
                failed_over = np.array([to for _l, _f, to in self._failovers[n_before:]])
            rev = self.live[self.order[::-1]]
            owner = np.where(rev.any(axis=0), self.order[L - 1 - rev.argmax(axis=0)], HOLD)
        else:
            rev = self.live[::-1]
            owner = np.where(rev.any(axis=0), L - 1 - rev.argmax(axis=0), HOLD)
        moved = owner != self.row_owner
        fresh = np.zeros(self.n, dtype=bool)
        fresh_blend = np.zeros(self.n)
        self.gains_dirty = True
        for layer, idx, _ix, blend, _same, _key in self._pending:
            sel = idx[owner[idx] == layer]
            fresh[sel] = True
            fresh_blend[sel] = blend
        restart = moved | fresh
        self.row_owner = owner
        self.owner = np.where(owner >= 0, self.row_layer[owner], HOLD) if self.standby else owner
        if restart.any():
            j = np.nonzero(restart)[0]
            # blend time: the new values' own blend; a lapse or release hands back over its blend (the longer
            # of the two when both happen at once); any other change of winner uses the handback time
            rel = self._release_blend[j]
            dur = np.where(fresh[j], fresh_blend[j], 0.0)
            dur = np.where(np.isnan(rel), dur, np.maximum(dur, rel))
            dur = np.where(moved[j] & ~fresh[j] & np.isnan(rel), self.handback, dur)
            if failed_over is not None:
                dur = np.where(moved[j] & np.isin(owner[j], failed_over), self.failover_blend, dur)
            self._restart(j, dur, now)
        self._release_blend[:] = np.nan
        self._live_changed = False

    def _restart(self, j: np.ndarray, dur: np.ndarray, now: float) -> None:
        """Joints j blend from what is applied now to their winner's values (or hold) over dur seconds."""
        owner = self.row_owner[j]
        held = owner == HOLD
        goal, ap = self.goal, self.applied
        if held.any():
            h = j[held]
            goal.q[h] = ap.q[h]                  # hold: keep the last applied target, hold gains, no feed-forward
            goal.ks[h] = self.hold_ks[h]
            goal.kd[h] = self.hold_kd[h]
            goal.tau[h] = 0.0
            d = j[~held]
            lay = owner[~held]
        else:
            d, lay = j, owner
        if len(d):
            goal.q[d] = self.q[lay, d]
            goal.ks[d] = self.ks[lay, d]
            goal.kd[d] = self.kd[lay, d]
            goal.tau[d] = self.tau[lay, d]
        slow = dur > 0
        if slow.all():
            s = j
        else:
            now_j = j[~slow]                     # no blend: the goal applies at once
            ap.q[now_j] = goal.q[now_j]
            ap.ks[now_j] = goal.ks[now_j]
            ap.kd[now_j] = goal.kd[now_j]
            ap.tau[now_j] = goal.tau[now_j]
            if len(self.blending):
                self.blending = np.setdiff1d(self.blending, now_j, assume_unique=True)
            if not slow.any():
                return
            s = j[slow]
            dur = dur[slow]
        self.src.q[s] = ap.q[s]
        self.src.ks[s] = ap.ks[s]
        self.src.kd[s] = ap.kd[s]
        self.src.tau[s] = ap.tau[s]
        self.blend_t0[s] = now
        self.blend_dur[s] = dur
        self.blending = np.union1d(self.blending, s)

    def _blend(self, now: float) -> None:
        self.gains_dirty = True
        b = self.blending
        frac = np.clip((now - self.blend_t0[b]) / self.blend_dur[b], 0.0, 1.0)
        for arr, a, g in ((self.applied.q, self.src.q, self.goal.q), (self.applied.ks, self.src.ks, self.goal.ks),
                          (self.applied.kd, self.src.kd, self.goal.kd),
                          (self.applied.tau, self.src.tau, self.goal.tau)):
            arr[b] = a[b] + (g[b] - a[b]) * frac
        done = frac >= 1.0
        if done.any():
            self.blending = b[~done]

    def live_counts(self) -> np.ndarray:
        """Live joints per public layer (both rows of a layer with a standby)."""
        per_row = self.live.sum(axis=1)
        return per_row[:len(self.layers)] + per_row[len(self.layers):] if self.standby else per_row

    def layer_live(self, layer: int) -> int:
        n = int(np.count_nonzero(self.live[layer]))
        return n + int(np.count_nonzero(self.live[layer + len(self.layers)])) if self.standby else n

    def owner_pose(self, i: int) -> str:
        o = self.row_owner[i]
        return "" if o == HOLD else self.pose_names[self.pose_id[o, i]]
