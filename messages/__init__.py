"""The messages and keys the application's agents exchange (as ROS keeps ``*_msgs`` packages).

Any agent, tool or test imports them from here; the runtime knows none of them.
"""

from cil.messages.body import (ArmReply, ArmRequest, CameraFrame, CameraRequest, HandPathCommand, JointState,
                               JointTrajectoryCommand, MotionStatus, SayRequest, StopRequest, TactileEvent,
                               TouchRequest)
from cil.messages.keys import Keys
from cil.messages.lesson import LessonReply
from cil.messages.memory import (ConceptState, EpisodeReport, ExportReply, ExportRequest, GenerateReply,
                                 GenerateRequest, ImportReply, ImportRequest, MemoryState, RecognitionScore,
                                 RecognizeReply, RecognizeRequest, RegenerationResult, SnapshotReply)
from cil.messages.perception import DemonstrationEvent, EffectLabel, EnrolPrompt
from cil.messages.reaction import Reaction
from cil.messages.teaching import DemoMark, EpisodeMark, EvalLabel, ResumeRequest, TeachingProgress, TeachingSession

__all__ = [
    "ArmReply", "ArmRequest", "CameraFrame", "CameraRequest", "ConceptState", "DemoMark", "DemonstrationEvent", "EffectLabel", "EnrolPrompt", "EpisodeMark",
    "EpisodeReport", "EvalLabel", "ExportReply", "ExportRequest", "GenerateReply", "GenerateRequest",
    "HandPathCommand", "ImportReply", "ImportRequest", "JointState", "JointTrajectoryCommand", "Keys", "LessonReply",
    "MemoryState", "MotionStatus", "Reaction", "RecognitionScore", "RecognizeReply", "RecognizeRequest",
    "RegenerationResult", "ResumeRequest", "SayRequest", "SnapshotReply", "StopRequest", "TactileEvent", "TeachingProgress", "TeachingSession",
    "TouchRequest",
]
