"""The Light-Chain domain (thesis Sec. 3.5.1, Figure 3.1).

A 10 x 10 room holds a primary, a secondary and a goal beacon at uniformly random places. Moving
within 1 unit of the primary beacon activates it for 30 time steps; within 1 unit of the secondary
beacon while the primary is active activates the secondary for 30 steps; within 1 unit of the goal
beacon while the secondary is active ends the episode with reward 100. Every other step gives -1.
Each beacon emits a light of its own colour (red, green or blue: a random permutation per task).

Actions: north, south, east, west, each moving the agent a uniformly random 0.9-1.1 units; a move
into a wall stops at the wall. The *problem-space* is 4-D (x, y, primary active, secondary active);
the *agent-space* is 6-D, the RGB range sensors: the north/south distance of the agent from the
red, green and blue lights (positive north of the light), then the east/west distances (positive
east of it).

Salience (Sec. 3.5.1): ``salient(t) = 1`` when at time t a beacon became activated for the first
time in the episode (the goal beacon "activates" when it is reached with the chain complete).

Not fixed by the thesis, chosen here: the agent starts each episode at a uniformly random place in
the room; an activation that happens while the beacon is active restarts its 30-step clock; the
clocks count down once per step before the beacons are checked.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

ROOM = 10.0
RADIUS = 1.0
ACTIVE_STEPS = 30
GOAL_REWARD = 100.0
STEP_REWARD = -1.0
MOVE_MIN, MOVE_MAX = 0.9, 1.1
ACTIONS = ("north", "south", "east", "west")
COLOURS = ("red", "green", "blue")
BEACONS = ("primary", "secondary", "goal")
AGENT_SPACE = ("red N/S", "green N/S", "blue N/S", "red E/W", "green E/W", "blue E/W")
AGENT_SPACE_DIM = 6
PROBLEM_SPACE_DIM = 4


@dataclass(frozen=True)
class LightChainTask:
    """One task: ``beacons[j]`` is the (x, y) of primary/secondary/goal, ``colours[j]`` its light (0 R, 1 G, 2 B)."""
    beacons: np.ndarray
    colours: np.ndarray

    @property
    def lights(self) -> np.ndarray:
        """(x, y) of the red, green and blue lights."""
        out = np.empty((3, 2))
        out[self.colours] = self.beacons
        return out


def random_task(rng: np.random.Generator) -> LightChainTask:
    return LightChainTask(beacons=rng.uniform(0.0, ROOM, size=(3, 2)), colours=rng.permutation(3).astype(np.int64))


def agent_space_np(xy: np.ndarray, lights: np.ndarray) -> np.ndarray:
    """Agent-space features of positions ``xy`` (n x 2) given the light positions (3 x 2)."""
    xy = np.atleast_2d(xy)
    return np.concatenate([xy[:, 1:2] - lights[None, :, 1], xy[:, 0:1] - lights[None, :, 0]], axis=1)


def ring_subgoals(rng: np.random.Generator, tasks: int) -> tuple[np.ndarray, np.ndarray]:
    """Light-Chain-like subgoals without the agents (synthetic ground truth for the clustering):
    per task three uniformly placed lights and, for each, the point where an agent enters its
    activation radius (distance U(0.8, 1): ring-shaped clusters); returns the agent-space features
    of Sec. 3.5.1 (signed N/S and E/W distances to the three lights), shape (3 * tasks, 6), and the
    light of each sample."""
    X, z = [], []
    for _ in range(tasks):
        lights = rng.uniform(0.0, 10.0, size=(3, 2))
        for c in range(3):
            r, th = rng.uniform(0.8, 1.0), rng.uniform(0.0, 2 * np.pi)
            X.append(agent_space_np(lights[c] + r * np.array([np.cos(th), np.sin(th)]), lights)[0])
            z.append(c)
    return np.array(X), np.array(z)


@njit(cache=True)
def agent_space(x, y, lights, out):
    for c in range(3):
        out[c] = y - lights[c, 1]
        out[3 + c] = x - lights[c, 0]


@njit(cache=True)
def agent_space_scaled(x, y, lights, out):
    """Agent-space scaled to [0, 1] for the Fourier basis (distances lie in [-10, 10])."""
    for c in range(3):
        out[c] = (y - lights[c, 1] + ROOM) / (2.0 * ROOM)
        out[3 + c] = (x - lights[c, 0] + ROOM) / (2.0 * ROOM)


@njit(cache=True)
def problem_space_scaled(state, out):
    out[0] = state[0] / ROOM
    out[1] = state[1] / ROOM
    out[2] = 1.0 if state[2] > 0 else 0.0
    out[3] = 1.0 if state[3] > 0 else 0.0


@njit(cache=True)
def reset(state, first):
    """Uniform random start; both beacons inactive. state = [x, y, primary clock, secondary clock]."""
    state[0] = np.random.random() * ROOM
    state[1] = np.random.random() * ROOM
    state[2] = 0.0
    state[3] = 0.0
    for j in range(3):
        first[j] = 0


@njit(cache=True)
def step(state, action, beacons, first):
    """Apply one action. Returns (reward, done, salient): salient is the index (0 primary,
    1 secondary, 2 goal) of the beacon that became active for the first time this episode, else -1."""
    dist = MOVE_MIN + (MOVE_MAX - MOVE_MIN) * np.random.random()
    x, y = state[0], state[1]
    if action == 0:
        y = min(ROOM, y + dist)
    elif action == 1:
        y = max(0.0, y - dist)
    elif action == 2:
        x = min(ROOM, x + dist)
    else:
        x = max(0.0, x - dist)
    state[0], state[1] = x, y
    if state[2] > 0:
        state[2] -= 1.0
    if state[3] > 0:
        state[3] -= 1.0
    salient = -1
    if math.hypot(x - beacons[0, 0], y - beacons[0, 1]) <= RADIUS:
        state[2] = ACTIVE_STEPS
        if first[0] == 0:
            first[0] = 1
            salient = 0
    if state[2] > 0 and math.hypot(x - beacons[1, 0], y - beacons[1, 1]) <= RADIUS:
        state[3] = ACTIVE_STEPS
        if first[1] == 0:
            first[1] = 1
            salient = 1
    if state[3] > 0 and math.hypot(x - beacons[2, 0], y - beacons[2, 1]) <= RADIUS:
        first[2] = 1
        return GOAL_REWARD, True, 2
    return STEP_REWARD, False, salient
