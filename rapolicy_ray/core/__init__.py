"""Small things every layer uses: name lookups with the closest valid choice, the robot clock, the robot
interface's sizes, progress bars, stages, Wilson intervals, store URIs.

Imports nothing of the package."""
