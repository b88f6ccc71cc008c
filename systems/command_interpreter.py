"""CommandInterpreter: the captioned sentence and the grasps seen on the table in, a Task out."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from v2c_drake.commands import Idle, Task, interpret

WAITING = Idle("waiting for the demonstration to end")


class CommandInterpreter(LeafSystem):
    """Input ``sentence`` (str; empty until the captioner has spoken) and ``grasps``
    (list[Grasp], whose labels say what is on the table); output ``task`` (a commands.Task).

    An empty sentence gives ``Idle("waiting ...")``; anything the robot cannot safely do gives
    ``Idle`` with the reason (see ``commands.interpret``). The grasps are read only once a
    sentence exists, so perception runs once, when it is needed.
    """

    def __init__(self):
        super().__init__()
        self.DeclareAbstractInputPort("sentence", AbstractValue.Make(""))
        self.DeclareAbstractInputPort("grasps", AbstractValue.Make([]))
        self.DeclareAbstractOutputPort("task", lambda: AbstractValue.Make(WAITING), self._calc_task)

    def _calc_task(self, context, output) -> None:
        sentence = self.GetInputPort("sentence").Eval(context)
        task: Task = WAITING
        if sentence:
            grasps = self.GetInputPort("grasps").Eval(context)
            task = interpret(sentence, [grasp.label for grasp in grasps])
        output.set_value(task)
