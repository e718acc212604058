"""The teaching studio: a local web application to demonstrate, teach, watch and correct the robot.

``dgac studio`` starts it (:func:`dgac.studio.server.serve`) and prints one URL with
a random token. The page (one HTML file shipped in ``static/``, no build step)
shows the live view of the reaching robot streamed over a WebSocket; the person
drives the hand (keyboard or mouse, through the robot's inverse kinematics),
records episodes (:mod:`dgac.studio.session`) or many teacher episodes at once
(:mod:`dgac.studio.batch`, in a separate process), saves them as a versioned Minari
dataset in the workspace (:mod:`dgac.studio.workspace`), teaches with ``dgac
teach`` in a separate process (:mod:`dgac.studio.jobs`), and plays and compares
the taught policy. FastAPI and uvicorn are imported only by the server module.
"""

from __future__ import annotations
