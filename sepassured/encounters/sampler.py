"""Tracks sampled from an encounter model (pure NumPy, seeded, vectorised over tracks).

How a track is drawn (the model README's recipe, as the Lincoln Laboratory samplers do it):

1. **Initial state**: every variable of the initial network in topological order, each
   bin drawn from its counts given its parents' bins (plus :data:`DIRICHLET_PRIOR`
   pseudo-counts per cell). A variable the caller fixes is set instead of drawn and
   its descendants are drawn given it: exact conditioning for ``G``, ``A`` and ``L``,
   which come first (the encounters fix mainland, "other" airspace and the layer).
2. **Dediscretisation**: a continuous variable's value is uniform within its bin, except
   in the bin that spans zero, where it is exactly 0 (the models' convention: no
   acceleration, level, not turning).
3. **Transitions at 1 Hz**: the next bins of acceleration, vertical rate and turn rate
   are drawn from the transition network given the current bins; a rate whose bin
   changes gets a new value within the new bin, one whose bin stays re-draws its value
   within the bin with the model's resample rate (per second), else keeps it. The
   altitude layer and airspeed bins follow the integrated altitude and speed (clipped to
   the model's limits, so a track above the top layer is in the top layer).
4. **Integration** over each second: the position moves at the current speed along the
   current heading, and altitude, speed and heading change by the current rates, so
   positions are exactly piecewise linear between the 1 Hz samples, with the velocity
   of each sample. Tracks whose speed leaves the model's range are drawn again (see
   :meth:`Sampler.tracks`).

Units inside: metres, seconds, m/s, degrees (heading clockwise from north); the model's
kt, kt/s, ft/min and ft are converted here.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import field

import numpy as np

from sepassured.encounters.bayes import EncounterModel, Network, load_model
from sepassured.errors import InputError
from sepassured.model import frozen
from sepassured.units import FPM_MPS, FT_M, KT_MPS

DIRICHLET_PRIOR = 1.0
"""Pseudo-count added to every cell of every count table, as Lincoln Laboratory's
``em_sample`` does: it only matters in parent states the data never saw (whose all-zero
columns would otherwise have no distribution), where it gives a uniform draw."""

LABEL_G, LABEL_A, LABEL_L, LABEL_V = "G", "A", "L", "v"
LABEL_ACCEL, LABEL_VRATE, LABEL_TURN = "\\dot v", "\\dot h", "\\dot \\psi"

DOMAIN_MAINLAND = 0
"""Bin of ``G`` for mainland USA (the file's 1)."""
MAX_DRAWS = 50
"""Batches :meth:`Sampler.tracks` draws before it gives up on a model whose tracks keep
leaving its speed range (a few per cent do over ten minutes; all of them means a bad file)."""
AIRSPACE_OTHER = 3
"""Bin of ``A`` for "other" airspace (A, E, F, G; the file's 4): where a small UAS flies."""


def _topological(net: Network) -> tuple[int, ...]:
    order: list[int] = []
    done: set[int] = set()
    while len(order) < len(net.labels):
        ready = [
            i
            for i in range(len(net.labels))
            if i not in done and all(p in done for p in net.parents[i])
        ]
        if not ready:
            raise InputError("encounter model", "G_initial", "the network has a cycle")
        order.extend(ready)
        done.update(ready)
    return tuple(order)


def _strides(net: Network, var: int) -> tuple[list[int], np.ndarray]:
    """``var``'s parents and their strides in its parent-state index (the first fastest):
    ``bins[:, parents] @ strides`` is :meth:`Network.parent_state`, in one product."""
    parents = list(net.parents[var])
    strides = np.cumprod([1] + [net.arity[p] for p in parents[:-1]]).astype(np.int64)
    return parents, strides


def _cdf(counts: np.ndarray, prior: float) -> np.ndarray:
    """Row-wise cumulative distribution of ``counts + prior`` (last column exactly 1)."""
    c = counts + prior
    totals = c.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.where(totals > 0, c / np.where(totals > 0, totals, 1.0), 1.0 / c.shape[1])
    cdf: np.ndarray = np.cumsum(p, axis=1)
    cdf[:, -1] = 1.0
    return cdf


def _draw(cdf: np.ndarray, rows: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The bin of each draw: the first column whose cumulative probability exceeds ``u``."""
    out: np.ndarray = np.minimum((cdf[rows] <= u[:, None]).sum(axis=1), cdf.shape[1] - 1)
    return out


@frozen
class ModelTrack:
    """One sampled track at 1 Hz: ``time_s`` (n,), everything else (n,) in SI.

    Position ``east_m``/``north_m`` from the start, ``alt_m`` the altitude the track was
    sampled at (above ground: the model's layers are AGL); between samples the aircraft
    flies straight at the sample's velocity."""

    time_s: np.ndarray = field(compare=False)
    east_m: np.ndarray = field(compare=False)
    north_m: np.ndarray = field(compare=False)
    alt_m: np.ndarray = field(compare=False)
    speed_mps: np.ndarray = field(compare=False)
    heading_deg: np.ndarray = field(compare=False)
    vertical_rate_mps: np.ndarray = field(compare=False)
    turn_rate_dps: np.ndarray = field(compare=False)
    accel_mps2: np.ndarray = field(compare=False)

    @property
    def position_m(self) -> np.ndarray:
        """(n, 3): east, north, altitude."""
        return np.stack([self.east_m, self.north_m, self.alt_m], axis=1)

    @property
    def velocity_mps(self) -> np.ndarray:
        """(n, 3): the velocity flown from each sample to the next (east, north, up)."""
        h = np.radians(self.heading_deg)
        return np.stack(
            [
                self.speed_mps * np.sin(h),
                self.speed_mps * np.cos(h),
                self.vertical_rate_mps,
            ],
            axis=1,
        )


class Sampler:
    """Sampling tables of one model (see the module docstring); cheap to reuse."""

    def __init__(self, model: EncounterModel, prior: float = DIRICHLET_PRIOR) -> None:
        self.model = model
        init, trans = model.initial, model.transition
        self.order = _topological(init)
        self.cdf_initial = tuple(None if c is None else _cdf(c, prior) for c in init.counts)
        self.cdf_transition = tuple(None if c is None else _cdf(c, prior) for c in trans.counts)
        self.i_l = model.index(LABEL_L)
        self.i_v = model.index(LABEL_V)
        self.i_rates = (model.index(LABEL_ACCEL), model.index(LABEL_VRATE), model.index(LABEL_TURN))
        next_of = dict(model.temporal_map)
        missing = [i for i in self.i_rates if i not in next_of]
        if missing:
            raise InputError(model.source, "labels_transition", "a rate has no (t+1) variable")
        self.i_next = tuple(next_of[i] for i in self.i_rates)
        for i in (self.i_l, self.i_v, *self.i_rates):
            if model.edges[i] is None:
                raise InputError(model.source, "boundaries", f"variable {i + 1} needs bin edges")
        # per-variable lookups, computed once (the transition loop runs every second)
        self._edges = {i: np.asarray(e) for i, e in enumerate(model.edges) if e is not None}
        self._zero = {i: model.zero_bin(i) for i in self._edges}
        self._strides_t = tuple(_strides(trans, i) for i in range(len(trans.labels)))

    # ---------------------------------------------------------------- initial network
    def initial_bins(
        self, rng: np.random.Generator, n: int, fixed: Mapping[str, int] | None = None
    ) -> np.ndarray:
        """(n, variables) bins of the initial network; ``fixed`` maps labels to bins."""
        net = self.model.initial
        bins = np.zeros((n, len(net.labels)), dtype=np.int64)
        given = {self.model.index(k): v for k, v in (fixed or {}).items()}
        for var, b in given.items():
            if not 0 <= b < net.arity[var]:
                raise InputError(
                    "encounter sampler",
                    net.labels[var],
                    f"bin {b} outside 0..{net.arity[var] - 1}",
                )
        u = rng.random((n, len(net.labels)))
        for var in self.order:
            if var in given:
                bins[:, var] = given[var]
                continue
            cdf = self.cdf_initial[var]
            assert cdf is not None
            bins[:, var] = _draw(cdf, net.parent_state(var, bins), u[:, var])
        return bins

    def values(self, rng: np.random.Generator, var: int, bins: np.ndarray) -> np.ndarray:
        """Values of ``var`` uniform within ``bins`` (exactly 0 in its zero bin)."""
        e = self._edges[var]
        u = rng.random(bins.shape)
        lo = e[bins]
        out: np.ndarray = lo + (e[bins + 1] - lo) * u
        zero = self._zero[var]
        if zero is not None:
            out[bins == zero] = 0.0
        return out

    def bin_of(self, var: int, values: np.ndarray) -> np.ndarray:
        """The bin of each value (values outside the model's range: the end bins)."""
        out: np.ndarray = np.searchsorted(self._edges[var][1:-1], values, side="right")
        return out

    # ---------------------------------------------------------------- tracks
    def tracks(
        self,
        rng: np.random.Generator,
        n: int,
        duration_s: int,
        *,
        fixed: Mapping[str, int] | None = None,
        alt_m: float | None = None,
        heading_deg: float = 0.0,
    ) -> tuple[ModelTrack, ...]:
        """``n`` tracks of ``duration_s`` seconds (``duration_s + 1`` samples).

        ``alt_m``: the starting altitude (default: uniform within the sampled layer);
        ``heading_deg``: the starting heading (the model has none). A track whose speed
        leaves the model's range (above 0, below the top edge) is drawn again, as Lincoln
        Laboratory's ``sample2track`` rejects it: a fixed-wing model track slowing to
        nothing is the random walk of the speed bins over minutes, not an aircraft."""
        if duration_s < 1:
            raise ValueError(f"encounter sampler: duration {duration_s} s: expected >= 1")
        out: list[ModelTrack] = []
        for _ in range(MAX_DRAWS):
            batch, good = self._batch(rng, n - len(out), duration_s, fixed, alt_m, heading_deg)
            out.extend(t for t, ok in zip(batch, good, strict=True) if ok)
            if len(out) == n:
                return tuple(out)
        raise InputError(
            self.model.source,
            "N_transition",
            f"{MAX_DRAWS} batches of tracks left the model's speed range: "
            f"only {len(out)} of {n} kept",
        )

    def _batch(
        self,
        rng: np.random.Generator,
        n: int,
        duration_s: int,
        fixed: Mapping[str, int] | None,
        alt_m: float | None,
        heading_deg: float,
    ) -> tuple[tuple[ModelTrack, ...], np.ndarray]:
        m = self.model
        trans = m.transition
        bins0 = self.initial_bins(rng, n, fixed)
        e_v = np.asarray(m.edges[self.i_v])
        alt_ft = (
            self.values(rng, self.i_l, bins0[:, self.i_l])
            if alt_m is None
            else np.full(n, alt_m / FT_M)
        )
        speed_kt = self.values(rng, self.i_v, bins0[:, self.i_v])
        rates = [self.values(rng, var, bins0[:, var]) for var in self.i_rates]
        heading = np.full(n, float(heading_deg))
        good = np.ones(n, dtype=bool)
        steps = duration_s + 1
        rec = np.zeros((8, n, steps))  # east, north, alt, speed, heading, accel, vrate, turn
        east = np.zeros(n)
        north = np.zeros(n)
        state = bins0.copy()
        n_t = len(trans.labels)
        rate_prob = [m.resample_rates[var] for var in self.i_rates]
        for k in range(steps):
            rec[:, :, k] = (east, north, alt_ft, speed_kt, heading, *rates)
            if k == steps - 1:
                break
            # the current state's bins: layer and speed follow the integrated values
            state[:, self.i_l] = self.bin_of(self.i_l, alt_ft)
            state[:, self.i_v] = self.bin_of(self.i_v, speed_kt)
            full = np.zeros((n, n_t), dtype=np.int64)
            full[:, : state.shape[1]] = state
            u = rng.random((n, 3))
            redraw = rng.random((n, 3))
            new_rates = []
            for j, (var, nxt) in enumerate(zip(self.i_rates, self.i_next, strict=True)):
                cdf = self.cdf_transition[nxt]
                assert cdf is not None
                strides = self._strides_t[nxt]
                new_bin = _draw(cdf, full[:, strides[0]] @ strides[1], u[:, j])
                fresh = self.values(rng, var, new_bin)
                change = (new_bin != state[:, var]) | (redraw[:, j] < rate_prob[j])
                new_rates.append(np.where(change, fresh, rates[j]))
                state[:, var] = new_bin
            # integrate one second with the current rates
            h = np.radians(heading)
            speed_mps = speed_kt * KT_MPS
            east = east + speed_mps * np.sin(h)
            north = north + speed_mps * np.cos(h)
            alt_ft = alt_ft + rates[1] / 60.0
            speed_kt = speed_kt + rates[0]
            good &= (speed_kt > e_v[0]) & (speed_kt < e_v[-1])
            heading = (heading + rates[2]) % 360.0
            rates = new_rates
        t = np.arange(steps, dtype=float)
        tracks = tuple(
            ModelTrack(
                time_s=t,
                east_m=rec[0, i],
                north_m=rec[1, i],
                alt_m=rec[2, i] * FT_M,
                speed_mps=rec[3, i] * KT_MPS,
                heading_deg=rec[4, i],
                accel_mps2=rec[5, i] * KT_MPS,
                vertical_rate_mps=rec[6, i] * FPM_MPS,
                turn_rate_dps=rec[7, i],
            )
            for i in range(n)
        )
        return tracks, good


@functools.lru_cache(maxsize=8)
def sampler_for(name_or_path: str) -> Sampler:
    """The :class:`Sampler` of a bundled model or model file (cached per process)."""
    return Sampler(load_model(name_or_path))
