"""
The vehicle simulator: a MuJoCo car whose four tires are the package's nodes, in lockstep.

``tire-shell sim`` and ``tire_shell_sim`` run a vehicle (``vehicle_file``, ``vehicle``) on a
road (``road``) through a scenario (``scenarios``); each simulation step goes out to the tire
nodes and their wrenches come back before the next one (``lockstep``); ``run`` starts the
wheels and the recorder as child processes and writes the summary.

Layer: the simulator sits above the node and the recorder (``node``, ``ros``) because it starts
them as child processes and speaks their topics; below ``cli``, which parses its arguments.
Modules here import the model, table and node layers and ``ros`` helpers, never ``cli``;
``vehicle``, ``road``, ``scenarios`` and ``vehicle_file`` import no ROS.
"""
