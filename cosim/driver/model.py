"""The driver in the loop (MODEL.md 4): perception -> delay -> IDM -> fuzzy-PD -> pedal.

One :class:`DriverModel` holds the state of all drivers, one row each, and is stepped once per
simulation step. Per step, for all vehicles at once:

1. **Attention** (:mod:`cosim.driver.distraction`): episodic distraction, 3 % stationary share.
2. **Field of view**: the leader is perceived when SUMO reports one and its net gap is within
   ``attentive_range`` (150 m) or, while distracted, ``distracted_range`` (5 m). By default
   (MODEL.md 4.1/4.4 as written) an unperceived leader is free road (gap = inf): a distracted
   driver speeds up towards v0 into whatever is ahead (measured on the ring, 150 drivers, 3 %
   distracted, no FCW: about 1,700 crashes in 90 minutes). With ``distracted_memory`` a driver
   who looks away keeps driving on the leader it last saw, assumed to hold the speed it had then
   (the remembered gap changes only with its own motion): it misses only a leader that slows
   during the glance (measured: 0 crashes in 10 minutes without FCW).
3. **Perception delay**: the perceived scene - gap, leader speed, *own speed* and whether the
   eyes were on the road - goes into a delay line of round(reaction_time / dt) steps
   (1.4 s = 14 steps at dt = 0.1 s) and the driver decides on the scene perceived 1.4 s ago.
   The acceleration feedback of the pedal controller is *not* delayed: it is the driver's feel of
   the car now (the moving average of the measured acceleration over ``accel_filter_window``,
   0.5 s = 5 samples, current sample included). The history starts back-filled with the first
   perception (module :mod:`cosim.driver.delay`).
4. **Driving state** from the delayed view: free flow (0) when no leader is perceived, following
   (1) otherwise, emergency (2) after an FCW alert (below). IDM (:mod:`cosim.driver.idm`) gives
   a_ref, clipped below at -b_max. ``delay_own_speed = False`` feeds IDM the current own speed
   instead (much more stable following; off by default to keep the whole scene 1.4 s old).
   **Standstill hold** (``standstill_hold``, ours): a stopped car (current speed <= stop_speed)
   whose delayed view shows a stopped leader keeps a_ref <= 0. Without it, IDM's "creep up to
   s0" combined with the 1.4 s delay makes a driver stopped behind a standing car pull away,
   notice its own motion 1.4 s late and bump into it (seen with cosim.dynamics: stop at 10 m,
   contact after three creep cycles). With it the driver waits, and pulls away 1.4 s after
   the leader does (a start-up delay, as in real queues). The hold applies only within
   ``standstill_gap`` (10 m) of the stopped leader: a car stopped far behind a standing one (the
   fleet starts from rest, 40 m apart) drives up to it.
5. **Fuzzy-PD pedal rate** on the normalised error e = clip((a_ref - a_filt) / a_max, -1, 1)
   (divided by b_max instead when negative):

       dp/dt = pedal_rate_max * fuzzy_class(e) + kp * e + kd * de/dt

   integrated with explicit Euler (the kd term as kd * (e - e_prev)), p clipped to [-1, 1]:
   the clip is the anti-windup. Defaults pedal_rate_max 2 /s, kp 0.3 /s, kd 0.4 (ours). Tuned
   in closed loop with cosim.dynamics' default car (and a point-mass car with a 0.2 s lag)
   behind a constant-speed leader at 15 m/s: without perception delay every class settles at
   the IDM equilibrium gap with no limit cycle; with the 1.4 s delay, followers with
   tau >= 1.6 s settle, shorter headways keep a delay-induced speed oscillation (tau 1.2 s:
   about +-1.6 m/s). A slower controller (1 /s, kd 0.15) adds lag to the 1.4 s delay and leaves
   oscillations up to tau 3 s; a faster one gains little and makes the aggressive curve ring
   with slow actuators (point mass with a 0.6 s lag, no perception delay).
6. **Pedal switch**: when the integrated pedal would change sign (throttle -> brake or back),
   the foot is in transit for ``pedal_switch_time`` (0.2 s = 2 steps): the output is 0 and the
   integrator holds 0; it resumes from 0 on the new pedal. A pedal at exactly 0 keeps the foot
   where it is (hovering over the last pedal).
7. **Emergency** (FCW): :meth:`DriverModel.alert` at time t_a sets an alert pending; at
   t_a + alert_reaction_time (1.3 s) the pedal is -1 (full brake). The 0.2 s foot movement is
   part of the 1.3 s: a driver still on the throttle at t_a + 1.1 s lifts off then, so the brake
   lands exactly at t_a + 1.3 s. Full braking holds at least ``emergency_min_duration`` (1 s)
   and ends at the first step where (a) the car is stopped (current speed <= stop_speed), or
   (b) the delayed view is attentive and shows no leader, or a leader that is not closing
   (own speed <= leader speed) at a gap > s0, or (c, ``emergency_exit_comfortable``) stopping
   behind the perceived leader now needs no more than the driver's comfortable deceleration
   beta, the closing speed over the room left after one more reaction time: (v - v_l)^2 /
   (2 (s - s0 - (v - v_l) T)) <= beta; IDM then brakes the rest of the way. Without (c) every
   alert ends in a standstill: the follower of a car that stopped is alerted in turn and a wave
   of full stops runs round the ring (measured: CAMP, 150 drivers, 10 min: 2,911 warnings,
   21 crashes caused by the braking, against 0 crashes without FCW). Then normal control resumes from p = -1 (the
   foot eases off the brake at the fuzzy-PD rate). Alerts for a driver already in emergency
   are ignored; a repeated alert while pending keeps the earliest alert time. With
   ``alert_ends_distraction`` (default) the alert also ends a distraction episode at once.
   With the defaults the exit check first looks at a view perceived 1.3 + 1.0 - 1.4 = 0.9 s
   after the alert, i.e. one taken with the eyes back on the road.

A driver removed after a crash and re-inserted (:meth:`DriverModel.reset_rows`) starts fresh:
delay and filter histories back-filled at the next step, pedal 0, no foot on a pedal, no
emergency or pending alert, attention re-drawn from the stationary law.
"""

from __future__ import annotations

import warnings

import numpy as np

from cosim.driver.delay import DelayLine, MovingAverage
from cosim.driver.distraction import Distraction
from cosim.driver.fuzzy import ArrayFuzzy
from cosim.driver.idm import idm_acceleration
from cosim.driver.params import DriverParams

FREE_FLOW, FOLLOWING, EMERGENCY = 0, 1, 2
STATE_NAMES = ("free_flow", "following", "emergency")
_EPS = 1e-6  # s, tolerance of time comparisons


def _steps(value: float, dt: float, name: str) -> int:
    k = int(round(value / dt))
    if abs(k * dt - value) > 1e-6:
        warnings.warn(
            f"{name} = {value:g} s is not a multiple of dt = {dt:g} s; using {k * dt:g} s",
            stacklevel=3,
        )
    return k


class DriverModel:
    """All drivers of a run, stepped once per simulation step.

    Parameters
    ----------
    population : cosim.driver.population.Population
        Per-driver tau (s), cls (0/1/2), alpha, beta (m/s^2), v0 (m/s), s0 (m), delta.
    params : DriverParams
    dt : float
        s, step length; reaction, switch and filter times are rounded to whole steps (a warning
        says so when that changes them).
    rng : numpy.random.Generator
        The driver's own stream (distraction).
    a_max, b_max : float
        m/s^2 > 0, the vehicle's maximum acceleration and deceleration: they normalise the
        acceleration error and b_max floors a_ref.

    Attributes (all (n,), updated by :meth:`step`)
    ----------------------------------------------
    pedal : float, last pedal output in [-1, 1] (> 0 throttle, < 0 brake)
    a_ref : float, m/s^2, last IDM reference acceleration
    a_filt : float, m/s^2, filtered measured acceleration
    state : int8, 0 free flow, 1 following, 2 emergency
    distracted : bool, eyes off the road now
    alert_pending : bool, an alert was received and full braking has not started yet
    alert_time : float, s, time of the pending alert (NaN if none)
    emergency_since : float, s, when full braking started (NaN if not in emergency)
    foot : int8, +1 on/over the throttle, -1 on/over the brake, 0 neither yet
    perceived_gap, perceived_leader_speed, perceived_speed : float, the delayed view acted on
        (gap inf where no leader was perceived)
    """

    def __init__(
        self,
        population,
        params: DriverParams,
        dt: float,
        rng: np.random.Generator,
        a_max: float,
        b_max: float,
    ):
        if not dt > 0:
            raise ValueError(f"dt = {dt!r} is invalid: must be > 0 s")
        if not (a_max > 0 and b_max > 0):
            raise ValueError(f"a_max = {a_max!r}, b_max = {b_max!r} are invalid: must be > 0 m/s^2")
        self.params = params
        self.dt = float(dt)
        self.a_max = float(a_max)
        self.b_max = float(b_max)
        n = population.n
        self.n = n
        self.tau = np.asarray(population.tau, dtype=float)
        self.cls = np.asarray(population.cls, dtype=np.int8)
        self.alpha = np.asarray(population.alpha, dtype=float)
        self.beta = np.asarray(population.beta, dtype=float)
        self.v0 = np.asarray(population.v0, dtype=float)
        self.s0 = np.asarray(population.s0, dtype=float)
        self.delta = float(population.delta)

        self.delay_steps = _steps(params.reaction_time, dt, "reaction_time")
        self.reaction_time = self.delay_steps * self.dt
        self.switch_time = _steps(params.pedal_switch_time, dt, "pedal_switch_time") * self.dt
        self.filter_steps = max(1, _steps(params.accel_filter_window, dt, "accel_filter_window"))
        self.alert_reaction_time = float(params.alert_reaction_time)

        self._fis = ArrayFuzzy(self.cls, params)
        self._delay = DelayLine(4, n, self.delay_steps)
        self._filter = MovingAverage(n, self.filter_steps)
        self._attention = Distraction(n, params, rng)
        self._scene = np.empty((4, n))
        self._mem_gap = np.full(n, np.inf)  # m, remembered gap (distracted_memory)
        self._mem_vl = np.zeros(n)  # m/s, remembered leader speed
        self._mem_ok = np.zeros(n, bool)  # a remembered leader exists

        self.pedal = np.zeros(n)
        self.a_ref = np.zeros(n)
        self.a_filt = np.zeros(n)
        self.state = np.zeros(n, dtype=np.int8)
        self.foot = np.zeros(n, dtype=np.int8)
        self.alert_pending = np.zeros(n, dtype=bool)
        self.alert_time = np.full(n, np.nan)
        self.emergency_since = np.full(n, np.nan)
        self.perceived_gap = np.full(n, np.inf)
        self.perceived_leader_speed = np.zeros(n)
        self.perceived_speed = np.zeros(n)
        self._emergency = np.zeros(n, dtype=bool)
        self._switch_end = np.full(n, -np.inf)
        self._e_prev = np.zeros(n)
        self._e_fresh = np.ones(n, dtype=bool)
        self._any_fresh = True
        self._n_pending = 0
        self._n_emergency = 0
        self._n_transit = 0

    # ------------------------------------------------------------------ properties
    @property
    def distracted(self) -> np.ndarray:
        """(n,) bool attention state (True: eyes off the road)."""
        return self._attention.distracted

    @property
    def emergency(self) -> np.ndarray:
        """(n,) bool, full braking after an alert."""
        return self._emergency

    # ------------------------------------------------------------------ API
    def alert(self, rows: np.ndarray, t: float) -> None:
        """FCW alert at time ``t`` (s) for the drivers ``rows`` (int indices or (n,) bool mask).

        Full braking (pedal -1) starts at ``t + alert_reaction_time`` and lasts until the exit
        rule of the module docstring holds.
        """
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        rows = rows.astype(np.intp, copy=False)
        rows = rows[~self._emergency[rows]]
        if rows.size == 0:
            return
        self.alert_time[rows] = np.fmin(self.alert_time[rows], t)
        self.alert_pending[rows] = True
        self._n_pending = int(self.alert_pending.sum())
        if self.params.alert_ends_distraction:
            self._attention.end_episode(rows, t)

    def distract(self, rows: np.ndarray, t: float, duration: float) -> None:
        """Force an eyes-off-road episode on ``rows`` from ``t`` for ``duration`` s (scripted
        scenarios); the episodic process resumes afterwards with an attentive period."""
        rows = np.asarray(rows, dtype=np.intp).reshape(-1)
        att = self._attention
        att.update(t)  # start everyone first, so the forced episode is not overwritten
        att.distracted[rows] = True
        att.phase_end[rows] = t + float(duration)

    def reset_rows(self, rows: np.ndarray, speed: np.ndarray | float = 0.0) -> None:
        """Fresh driver state for ``rows`` (re-inserted after a crash) at ``speed`` (m/s)."""
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        rows = rows.astype(np.intp, copy=False)
        self._delay.reset_rows(rows)
        self._filter.reset_rows(rows)
        self._mem_ok[rows] = False
        self._attention.restart_rows(rows)
        self._attention.distracted[rows] = False
        self.pedal[rows] = 0.0
        self.foot[rows] = 0
        self._switch_end[rows] = -np.inf
        self._emergency[rows] = False
        self.emergency_since[rows] = np.nan
        self.alert_pending[rows] = False
        self.alert_time[rows] = np.nan
        self._e_fresh[rows] = True
        self._any_fresh = True
        self._n_pending = int(self.alert_pending.sum())
        self._n_emergency = int(self._emergency.sum())
        v = np.broadcast_to(np.asarray(speed, dtype=float), rows.shape)
        self.perceived_gap[rows] = np.inf
        self.perceived_speed[rows] = v
        self.perceived_leader_speed[rows] = v
        self.a_ref[rows] = idm_acceleration(
            v, np.full(rows.size, np.inf), v, self.v0[rows], self.tau[rows], self.s0[rows],
            self.alpha[rows], self.beta[rows], self.delta, b_floor=self.b_max,
        )
        self.a_filt[rows] = 0.0
        self.state[rows] = FREE_FLOW

    def step(
        self,
        t: float,
        speed: np.ndarray,
        accel: np.ndarray,
        gap: np.ndarray,
        leader_speed: np.ndarray,
        leader_present: np.ndarray,
    ) -> np.ndarray:
        """Advance all drivers to time ``t`` and return the pedal, (n,) in [-1, 1].

        Parameters
        ----------
        t : float
            s, the current simulation time (one call per step, increasing by dt).
        speed : (n,) float, m/s
            Own speed now (ground truth).
        accel : (n,) float, m/s^2
            Measured acceleration now (filtered here).
        gap : (n,) float, m
            Net bumper-to-bumper gap to the leader; inf or NaN where there is none.
        leader_speed : (n,) float, m/s
            Leader speed (anything where there is no leader).
        leader_present : (n,) bool
            SUMO reports a leader.

        Returns
        -------
        pedal : (n,) float
            The model's ``pedal`` array (do not modify; copy to keep).
        """
        p = self.params
        # 1-2. attention and field of view
        distracted = self._attention.update(t)
        if distracted.any():
            vis = np.where(distracted, p.distracted_range, p.attentive_range)
        else:
            vis = p.attentive_range
        seen = leader_present & (gap <= vis)
        scene = self._scene
        if p.distracted_memory:
            # eyes off the road: the driver carries on with the leader it last saw, assumed to
            # keep its last seen speed; the remembered gap changes with the own motion only
            mem_gap, mem_vl, mem_ok = self._mem_gap, self._mem_vl, self._mem_ok
            blind = distracted & ~seen & mem_ok
            mem_gap += np.where(blind, (mem_vl - speed) * self.dt, 0.0)
            np.copyto(mem_gap, gap, where=seen)
            np.copyto(mem_vl, leader_speed, where=seen)
            mem_ok[:] = seen | blind
            scene[0] = np.where(seen, gap, np.where(blind, np.maximum(mem_gap, 0.0), np.inf))
            scene[1] = np.where(seen, leader_speed, np.where(blind, mem_vl, speed))
        else:
            scene[0] = np.where(seen, gap, np.inf)
            scene[1] = np.where(seen, leader_speed, speed)
        scene[2] = speed
        np.logical_not(distracted, out=scene[3], casting="unsafe")
        # 3. delay
        d_gap, d_vl, d_v, d_att = self._delay.step(scene)
        self.perceived_gap = d_gap
        self.perceived_leader_speed = d_vl
        self.perceived_speed = d_v
        # 4. reference acceleration on the delayed view (anticipated to now, if enabled)
        if p.anticipation:
            # temporal anticipation (Treiber, Kesting & Helbing 2006, Physica A 360, eq. 9):
            # the driver extrapolates the gap it perceived T ago with the relative speed it
            # perceived then; the leader keeps its perceived speed
            with np.errstate(invalid="ignore"):
                a_gap = np.maximum(d_gap - self.reaction_time * (d_v - d_vl), 0.1)
            a_gap = np.where(np.isfinite(d_gap), a_gap, np.inf)
        else:
            a_gap = d_gap
        a_ref = idm_acceleration(
            d_v if p.delay_own_speed else speed, a_gap, d_vl, self.v0, self.tau, self.s0,
            self.alpha, self.beta, self.delta, b_floor=self.b_max,
        )
        if p.standstill_hold:
            hold = (speed <= p.stop_speed) & (d_vl <= p.stop_speed) & (d_gap <= p.standstill_gap)
            np.minimum(a_ref, 0.0, out=a_ref, where=hold)
        self.a_ref = a_ref
        # 5. fuzzy-PD pedal rate
        a_f = self._filter.step(accel)
        self.a_filt = a_f
        da = a_ref - a_f
        e = da * np.where(da >= 0.0, 1.0 / self.a_max, 1.0 / self.b_max)
        np.minimum(e, 1.0, out=e)  # clip to [-1, 1] (np.clip's wrapper costs ~7 us)
        np.maximum(e, -1.0, out=e)
        if self._any_fresh:
            self._e_prev = np.where(self._e_fresh, e, self._e_prev)
            self._e_fresh[:] = False
            self._any_fresh = False
        rate = self._fis(e)
        rate *= p.pedal_rate_max
        rate += p.kp * e
        dp = rate * self.dt
        dp += p.kd * (e - self._e_prev)
        self._e_prev = e
        ped = self.pedal + dp
        np.minimum(ped, 1.0, out=ped)
        np.maximum(ped, -1.0, out=ped)
        # 6. pedal switch
        foot = self.foot
        if self.switch_time > 0:
            if self._n_transit:
                transit = t < self._switch_end - _EPS
                ped[transit] = 0.0
                self._n_transit = int(transit.sum())
            else:
                transit = None
            switch = ((foot > 0) & (ped < 0.0)) | ((foot < 0) & (ped > 0.0))
            if transit is not None:
                switch &= ~transit
            if switch.any():
                foot[switch] = np.where(ped[switch] > 0.0, 1, -1)
                ped[switch] = 0.0
                self._switch_end[switch] = t + self.switch_time
                self._n_transit += int(switch.sum())
        np.copyto(foot, np.sign(ped).astype(np.int8), where=ped != 0.0)
        # 7. emergency
        if self._n_pending:
            self._alerts_due(t, ped)
        em = self._emergency
        if self._n_emergency:
            self._emergency_exit(t, speed, d_gap, d_vl, d_v, d_att)
            ped[em] = -1.0
            foot[em] = -1
            self._switch_end[em] = -np.inf
        self.pedal = ped
        state = self.state
        state[:] = np.isfinite(d_gap)
        if self._n_emergency:
            state[em] = EMERGENCY
        return ped

    # ------------------------------------------------------------------ internals
    def _alerts_due(self, t: float, ped: np.ndarray) -> None:
        t_act = self.alert_time + self.alert_reaction_time
        pre = self.alert_pending & (t >= t_act - self.switch_time - _EPS)
        if not pre.any():
            return
        # foot leaves the throttle so that it lands on the brake exactly at t_act
        lift = pre & ((self.foot > 0) | (ped > 0.0)) & (t < t_act - _EPS)
        if lift.any():
            ped[lift] = 0.0
            self.foot[lift] = -1
            self._switch_end[lift] = t_act[lift]
            self._n_transit = max(self._n_transit, 1)
        go = self.alert_pending & (t >= t_act - _EPS)
        if go.any():
            self._emergency |= go
            self.emergency_since[go] = t
            self.alert_pending[go] = False
            self.alert_time[go] = np.nan
            self._switch_end[go] = -np.inf
            self._n_pending = int(self.alert_pending.sum())
            self._n_emergency = int(self._emergency.sum())

    def _emergency_exit(self, t, speed, d_gap, d_vl, d_v, d_att) -> None:
        em = self._emergency
        held = em & (t - self.emergency_since >= self.params.emergency_min_duration - _EPS)
        if not held.any():
            return
        safe_view = (d_att > 0.5) & (
            np.isinf(d_gap) | ((d_v <= d_vl) & (d_gap > self.s0))
        )
        if self.params.emergency_exit_comfortable:
            # the threat is handled once stopping behind the perceived leader takes no more than
            # the comfortable deceleration: IDM brakes the rest of the way
            with np.errstate(divide="ignore", invalid="ignore"):
                room = d_gap - self.s0 - np.maximum(d_v - d_vl, 0.0) * self.reaction_time
                need = np.where(room > 0.0, np.maximum(d_v - d_vl, 0.0) ** 2 / (2.0 * room), np.inf)
            safe_view |= (d_att > 0.5) & np.isfinite(d_gap) & (need <= self.beta)
        leave = held & ((speed <= self.params.stop_speed) | safe_view)
        if leave.any():
            em &= ~leave
            self.emergency_since[leave] = np.nan
            self._n_emergency = int(em.sum())
