"""Pocman mazes (paper sec. 5): an ASCII maze and sensor/slip/reward parameters -> exact POMDP.

A maze is written in ASCII, one line per row::

    S..#
    .##.
    ...P

``#`` is a wall, ``.`` a free cell, ``S`` a start cell (the start belief is
uniform over the ``S`` cells), ``P`` the one pellet cell.  Rows must all be
equally long (trailing spaces are ignored).  The border is *implied*:
everything outside the rectangle is a wall, so a ``#`` frame may be written
but is never needed.  Rows and columns are counted from 1, as an editor
does, and a cell's state is named ``r<row>c<column>`` after its place in
the text as written.

The package: :mod:`~psrverify.pocman.maze` (the grid), :mod:`~psrverify.pocman.dynamics`
(parameters, the slip model, the pellet-reset walk, the POMDP), :mod:`~psrverify.pocman.shapes`
(every maze of a box) and :mod:`~psrverify.pocman.mdp` (the exact MDP with the cell visible;
imported on its own, as it needs :mod:`psrverify.linalg`, which reading a spec does not load).

Dynamics (DESIGN.md "Model conventions"):

* actions ``N, E, S, W`` in that order; an action moves as intended with
  probability ``action_success`` (9/10) and slips to each perpendicular
  direction with probability ``(1 - action_success) / 2`` (1/20 each); a move
  into a wall (also a slipped one) leaves the agent in place;
* the agent cannot see its cell; each listed sensor reports wall/no-wall in
  its direction, correct with probability ``sensor_accuracy`` (19/20),
  independently.  The *reading* is the integer whose binary digits are the
  sensors in the order listed, first sensor = most significant bit, bit 1 =
  no wall: with sensors ``N, W``, ``2`` (binary 10) means no wall to the
  north and a wall to the west;
* rewards are folded into observations (paper sec. 3.1): the observation
  after a step is ``observation_label(reading, reward)``, e.g. ``"2-1"``; the
  reading is a noisy reading of the *next* cell and the reward is
  ``pellet_reward`` (+10) when the next cell is the pellet, else
  ``step_reward`` (-1);
* a PSR needs a process that goes on, so from the pellet cell every action
  resets the agent to the start belief, with the ordinary observation of the
  new cell and ``step_reward``.

Observations are every reading with the step reward, then every reading
with the pellet reward, readings ascending: for two sensors
``0-1 1-1 2-1 3-1 0+10 1+10 2+10 3+10``.

>>> picture = Maze.parse("S..#\\n.##.\\n...P")     # the maze above: 9 free cells
>>> picture.height, picture.width, len(picture.cells), picture.starts, picture.pellet
(3, 4, 9, ((1, 1),), (3, 4))
>>> maze = Maze.parse("S.P")
>>> model = build_pomdp(maze, PocmanParams(sensors=("W", "E")), name="corridor")
>>> model.states, model.observations[:4]
(('r1c1', 'r1c2', 'r1c3'), ('0-1', '1-1', '2-1', '3-1'))
>>> model.transition[1][0]   # East from r1c1: 9/10 east, slips N and S bump
(Fraction(1, 10), Fraction(9, 10), Fraction(0, 1))
"""

from __future__ import annotations

from psrverify.pocman.dynamics import (
    PERPENDICULAR as PERPENDICULAR,
    PocmanParams as PocmanParams,
    arrivals as arrivals,
    build_pomdp as build_pomdp,
    move_units as move_units,
    noise_free_walks as noise_free_walks,
    observation_rewards as observation_rewards,
    occupiable as occupiable,
    sensor_reading as sensor_reading,
)
from psrverify.pocman.maze import (
    DIRECTIONS as DIRECTIONS,
    FREE as FREE,
    PELLET as PELLET,
    START as START,
    WALL as WALL,
    Cell as Cell,
    Maze as Maze,
    cell_name as cell_name,
    is_cell_name as is_cell_name,
    render as render,
    towards as towards,
)
from psrverify.pocman.shapes import (
    connected_shapes as connected_shapes,
    maze_rows as maze_rows,
    shape_neighbour as shape_neighbour,
)

__all__ = [
    "arrivals",
    "build_pomdp",
    "Cell",
    "cell_name",
    "connected_shapes",
    "DIRECTIONS",
    "FREE",
    "is_cell_name",
    "Maze",
    "maze_rows",
    "move_units",
    "noise_free_walks",
    "observation_rewards",
    "occupiable",
    "PELLET",
    "PERPENDICULAR",
    "PocmanParams",
    "render",
    "sensor_reading",
    "shape_neighbour",
    "START",
    "towards",
    "WALL",
]
