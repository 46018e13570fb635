"""One car for ``ros2 launch pmeds_ros pmeds.launch.py [use_sim:=true] [record:=true] ...``.

The graph is ``config/graph.yaml``, planned by the same pure function that ``bringup`` uses
(:func:`pmeds_ros.tools.graph.plan`), so both start the same nodes with the same parameters
and remappings.  ``launch`` and ``launch_ros`` are imported only inside the functions that
need them: this file can be imported (and tested) where they are not installed.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

from pmeds_ros.tools.graph import default_graph, NodePlan, PACKAGE, plan


def node_plans(arguments: Mapping[str, Any]) -> list[NodePlan]:
    """Return the processes of the graph for the launch arguments (the bring-up's planner)."""
    return plan(default_graph(), arguments)


def node_action(node_plan: NodePlan, node_class: Callable[..., Any],
                on_exit: Any = None) -> Any:
    """Build one launch_ros ``Node`` action from a plan."""
    return node_class(
        package=PACKAGE, executable=node_plan.executable, name=node_plan.name,
        namespace=node_plan.namespace or '',
        parameters=[*node_plan.params_files, dict(node_plan.parameters)],
        remappings=list(node_plan.remappings), respawn=node_plan.respawn,
        respawn_delay=node_plan.respawn_delay, output='screen', on_exit=on_exit)


def launch_setup(context: Any, *args: Any, **kwargs: Any) -> list[Any]:
    """Plan the graph from the launch configurations (an ``OpaqueFunction`` body)."""
    from launch.actions import Shutdown
    from launch_ros.actions import Node
    names = default_graph().arguments
    given = {k: v for k, v in context.launch_configurations.items() if k in names}
    actions = []
    for p in node_plans(given):
        stop = [Shutdown(reason=f'required node {p.name} is gone')] \
            if p.required and not p.respawn else None
        actions.append(node_action(p, Node, stop))
    return actions


def generate_launch_description():
    """Declare the graph's arguments and plan the nodes once they are known."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    graph = default_graph()
    declared = []
    for name, spec in graph.arguments.items():
        default = spec['default']
        text = str(default).lower() if isinstance(default, bool) else str(default)
        declared.append(DeclareLaunchArgument(name, default_value=text,
                                              description=spec.get('description', '')))
    return LaunchDescription([*declared, OpaqueFunction(function=launch_setup)])
