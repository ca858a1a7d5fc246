"""Named, seeded populations of virtual users (issue 29, docs/users.md): who a clinic fits one device to.

A population is a Latin-hypercube sample of stature and BMI over its ranges (each of ``n`` equal slices of either
range holds one user), with the sexes balanced, drawn from ``numpy.random.default_rng(seed)``: the same name, size
and seed give the same users. ``held_out`` of them, spread over the statures (every ``n / held_out``-th by height),
are kept out of training for the evaluation of a controller on bodies it has not seen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exocrutch.anthropometry import UserError, check_user


class PopulationError(ValueError):
    """An unknown population or a bad size, seed or split (one line)."""


@dataclass(frozen=True)
class PopulationSpec:
    """The ranges a named population spans."""

    height: tuple[float, float]  # m
    bmi: tuple[float, float]  # kg/m²
    sexes: tuple[str, ...] = ("m", "f")


#: "clinic": the statures a clinic fits one exoskeleton to (issue 29: 1.50–1.95 m) and BMI 18–32 (WHO normal
#: to obese class I), women and men: 40.5–121.7 kg
POPULATIONS = {"clinic": PopulationSpec(height=(1.50, 1.95), bmi=(18.0, 32.0))}
SPLITS = ("all", "train", "held_out")


@dataclass(frozen=True)
class User:
    """One virtual user: the numbers a clinician types into the device."""

    name: str
    height: float  # m
    mass: float  # kg
    sex: str  # "m" | "f"

    @property
    def bmi(self) -> float:
        return self.mass / self.height**2

    def env_kwargs(self) -> dict:
        """The ``EnvConfig`` fields that put this user in an environment."""
        return {"user_height": self.height, "user_mass": self.mass, "user_sex": self.sex}


@dataclass(frozen=True)
class Population:
    name: str
    seed: int
    users: tuple[User, ...]
    held_out_index: tuple[int, ...]  # into ``users``

    @property
    def held_out(self) -> list[User]:
        return [self.users[i] for i in self.held_out_index]

    @property
    def train(self) -> list[User]:
        return [u for i, u in enumerate(self.users) if i not in self.held_out_index]

    def split(self, which: str) -> list[User]:
        """``"all"``, ``"train"`` or ``"held_out"``."""
        if which not in SPLITS:
            raise PopulationError(f"split {which!r} is not one of {', '.join(SPLITS)}")
        return list(self.users) if which == "all" else getattr(self, which)


def _latin(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    return lo + (rng.permutation(n) + rng.random(n)) / n * (hi - lo)


def population(name: str = "clinic", n: int = 20, seed: int = 0, held_out: int = 5) -> Population:
    """The population ``name`` of ``n`` users drawn with ``seed``, ``held_out`` of them kept out of training."""
    if name not in POPULATIONS:
        raise PopulationError(f"unknown population {name!r}; allowed: {', '.join(POPULATIONS)}")
    for what, v, lo in (("n", n, 2), ("held_out", held_out, 1), ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise PopulationError(f"{what}={v!r} is not allowed: it must be an integer >= {lo}")
    if held_out >= n:
        raise PopulationError(f"held_out={held_out} must be smaller than n={n} (some users must be left to train on)")
    spec = POPULATIONS[name]
    rng = np.random.default_rng(seed)
    heights = _latin(rng, n, *spec.height)
    bmis = _latin(rng, n, *spec.bmi)
    sexes = rng.permutation(np.resize(np.array(spec.sexes), n))
    users = []
    for i, (h, b, s) in enumerate(zip(heights, bmis, sexes)):
        h = round(float(h), 3)
        user = User(f"{name}-{i:02d}", h, round(float(b) * h**2, 1), str(s))
        try:
            check_user(user.height, user.mass, user.sex)
        except UserError as e:  # a spec outside what the scaling allows
            raise PopulationError(f"population {name!r}: {e}") from None
        users.append(user)
    by_height = np.argsort(heights, kind="stable")
    ranks = ((np.arange(held_out) + 0.5) * n / held_out).astype(int)
    return Population(name, int(seed), tuple(users), tuple(sorted(int(i) for i in by_height[ranks])))
