"""The screw cell: scenario, Drake station diagram, servo controller and the whole job.

``cell`` wires ``perception``, ``planning`` and ``quality`` together; none of them imports it.
"""
