"""The motion vocabulary: expressive, companion-like behaviours and the modifiers they accept.

Each behaviour has a third-person clause (for the generation prompt), an imperative (for the spoken
command), a fine-grained description, the modifiers it takes and the words that name it in free text.
``{side}`` is a paw side (left/right), ``{direction}`` a turning or stepping direction.
The choreographer (pipeline/generation/choreography/primitives.py) gives every name here its own motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TEMPOS = {"slowly": 1.4, "": 1.0, "quickly": 0.7}
AMPLITUDES = {"gently": 0.65, "": 1.0, "energetically": 1.3}
SIDES = ("left", "right")
DIRECTIONS = ("left", "right")
REPETITION_WORDS = {1: "once", 2: "twice", 3: "three times"}


@dataclass(frozen=True)
class Behaviour:
    name: str
    clause: str  # "sits down"
    command: str  # "sit down"
    description: str  # what a viewer sees
    seconds: float  # base duration of one repetition
    keywords: tuple[str, ...]  # words that name it in a free-text prompt
    sided: bool = False  # takes {side}
    directed: bool = False  # takes {direction}
    repeatable: bool = False  # takes repetitions
    scalable: bool = True  # takes tempo and amplitude
    # The shortest share of ``seconds`` the robot can perform it in: "quickly" (TEMPOS) is no quicker than this.
    fastest: float = 0.0
    # How far it turns the robot's heading (rad): the choreographer turns it this far, and the alignment gate
    # checks a recognised turn against the heading the extraction measured.
    turn: float = 0.0
    # Steps its feet in a gait, in place or travelling: the alignment gate checks a recognised gait against the
    # travel the extraction measured.
    gait: bool = False
    # How far one repetition carries the robot at amplitude 1 (m, forward and to its left; a side-step's
    # toward its direction): the choreographer walks it this far, the alignment gate reads the direction.
    travel: tuple[float, float] = (0.0, 0.0)


VOCABULARY: tuple[Behaviour, ...] = (
    Behaviour(
        "sit",
        "sits down on its haunches",
        "sit down",
        "lowers its hindquarters to the floor and raises its chest, front legs straight",
        3.0,
        ("sit",),
    ),
    Behaviour(
        "lie_down",
        "lies down flat",
        "lie down",
        "folds all four legs and lowers its belly close to the floor",
        3.5,
        ("lie down", "lay down", "lie"),
    ),
    Behaviour(
        "beg",
        "sits up and begs with both front paws",
        "beg",
        "sits back on its rear legs and holds both front paws up near its chest",
        3.5,
        ("beg",),
    ),
    Behaviour(
        "bow",
        "bows its head and chest",
        "take a bow",
        "lowers its front body and head while the hind legs stay upright, then rises",
        2.5,
        ("bow",),
    ),
    Behaviour(
        "play_bow",
        "does a playful play bow",
        "play bow",
        "drops its chest low with the rear held high, bouncing slightly as an invitation to play",
        3.0,
        ("play bow", "playful bow"),
    ),
    Behaviour(
        "stretch",
        "stretches its whole body",
        "stretch",
        "pushes its front legs forward and its hips back, lengthening the spine",
        3.5,
        ("stretch",),
    ),
    Behaviour(
        "wave_paw",
        "waves its {side} front paw",
        "wave your {side} front paw",
        "lifts the {side} front paw to chest height and swings it from side to side",
        2.5,
        ("wave",),
        sided=True,
        repeatable=True,
    ),
    Behaviour(
        "shake_paw",
        "offers its {side} paw for a handshake",
        "shake hands with your {side} paw",
        "raises the {side} front paw forward and moves it up and down as in a handshake",
        2.5,
        ("shake hands", "handshake", "give paw", "paw shake"),
        sided=True,
        repeatable=True,
    ),
    Behaviour(
        "shake_off",
        "shakes its body as if drying off",
        "shake yourself off",
        "rapidly rolls its body left and right around the spine",
        2.0,
        ("shake off", "shake itself", "dry off"),
        repeatable=True,
    ),
    Behaviour(
        "nod",
        "nods its head",
        "nod",
        "pitches its front body down and up in small nods",
        2.0,
        ("nod",),
        repeatable=True,
    ),
    Behaviour(
        "look_around",
        "looks around curiously",
        "look around",
        "turns its body to look left, then right, keeping its feet planted",
        3.5,
        ("look around", "look"),
    ),
    Behaviour(
        "tilt",
        "tilts its head to the {direction}",
        "tilt your head to the {direction}",
        "rolls its body to the {direction} as if tilting its head in curiosity, then back",
        2.0,
        ("tilt",),
        directed=True,
    ),
    Behaviour(
        "dance",
        "dances happily",
        "dance",
        "bounces rhythmically while swaying side to side and lifting its front paws in turn",
        4.0,
        ("dance", "boogie"),
        repeatable=True,
    ),
    Behaviour(
        "sway",
        "sways from side to side",
        "sway side to side",
        "shifts its weight left and right with its feet planted",
        3.0,
        ("sway",),
        repeatable=True,
    ),
    Behaviour(
        "hop",
        "hops in place",
        "hop",
        "makes small quick jumps, all four feet leaving the floor",
        1.6,
        ("hop",),
        repeatable=True,
    ),
    Behaviour(
        "jump",
        "jumps up",
        "jump",
        "crouches, then springs up with all four legs and lands softly",
        2.2,
        ("jump", "leap"),
        repeatable=True,
    ),
    Behaviour(
        "spin",
        "spins around in a full circle to the {direction}",
        "spin around to the {direction}",
        "steps its feet around to turn a full circle in place",
        4.5,
        ("spin", "full circle", "twirl"),
        directed=True,
        fastest=0.9,  # at 0.7 (quickly) the legs cross each other mid-turn; at 0.8 6 of 20 takes still did
        turn=2 * math.pi,
    ),
    Behaviour(
        "turn_around",
        "turns around to the {direction}",
        "turn around to the {direction}",
        "steps in place to turn half a circle and face the other way",
        3.0,
        ("turn around", "face away"),
        directed=True,
        turn=math.pi,
    ),
    Behaviour(
        "pounce",
        "pounces forward playfully",
        "pounce",
        "crouches low on its rear legs, then lunges its front body forward",
        2.5,
        ("pounce", "lunge"),
    ),
    Behaviour(
        "crouch",
        "crouches low",
        "crouch down",
        "bends all four legs to lower its body while staying level",
        2.5,
        ("crouch", "squat", "duck"),
    ),
    Behaviour(
        "stomp",
        "stomps its {side} front foot",
        "stomp your {side} front foot",
        "lifts the {side} front foot high and brings it down firmly",
        1.6,
        ("stomp",),
        sided=True,
        repeatable=True,
    ),
    Behaviour(
        "march",
        "marches in place",
        "march in place",
        "lifts its feet high in a steady rhythm without moving from the spot",
        3.0,
        ("march", "step in place"),
        repeatable=True,
        gait=True,
    ),
    Behaviour(
        "back_up",
        "backs up a few steps",
        "back up",
        "walks backwards a short distance with small steps",
        3.0,
        ("back up", "backward", "back away", "step back"),
        repeatable=True,
        gait=True,
        travel=(-0.25, 0.0),
    ),
    Behaviour(
        "side_step",
        "side-steps to the {direction}",
        "step to the {direction}",
        "walks sideways to the {direction} with small crossing steps",
        3.0,
        ("side-step", "side step", "sidestep", "step sideways"),
        directed=True,
        repeatable=True,
        gait=True,
        travel=(0.0, 0.18),
    ),
    Behaviour(
        "walk_forward",
        "walks forward a few steps",
        "walk forward",
        "walks ahead a short distance with a relaxed gait",
        3.0,
        ("walk", "come here", "step forward"),
        repeatable=True,
        gait=True,
        travel=(0.35, 0.0),
    ),
    Behaviour(
        "rear_up",
        "rears up on its hind legs",
        "rear up",
        "lifts both front legs off the floor and raises its chest high, then comes back down",
        3.0,
        ("rear up", "stand on hind legs", "hind legs"),
    ),
    Behaviour(
        "high_five",
        "gives a high five with its {side} paw",
        "high five with your {side} paw",
        "raises the {side} front paw high and forward, holds it, then sets it down",
        2.5,
        ("high five", "high-five"),
        sided=True,
    ),
    Behaviour(
        "scratch",
        "scratches behind its ear with a {side} hind leg",
        "scratch with your {side} hind leg",
        "lifts the {side} hind leg forward toward its head and moves it quickly up and down",
        3.0,
        ("scratch",),
        sided=True,
    ),
    Behaviour(
        "wiggle",
        "wiggles its hips",
        "wiggle your hips",
        "swings its hindquarters left and right like wagging a tail",
        2.5,
        ("wiggle", "wag"),
        repeatable=True,
    ),
    Behaviour(
        "bounce",
        "bounces up and down",
        "bounce",
        "bobs its body up and down by bending all four legs",
        2.0,
        ("bounce", "bob"),
        repeatable=True,
    ),
    Behaviour(
        "stand_tall",
        "stands up tall and proud",
        "stand tall",
        "straightens all its legs to raise its body as high as it can",
        2.5,
        ("stand tall", "stand up tall", "proud"),
    ),
    Behaviour(
        "cower",
        "cowers shyly",
        "cower",
        "crouches with its front body lowered and its head tucked, as if shy",
        3.0,
        ("cower", "shy", "hide"),
    ),
    Behaviour(
        "lean",
        "leans to the {direction}",
        "lean to the {direction}",
        "shifts its body over to the {direction} side with its feet planted, then back",
        2.5,
        ("lean",),
        directed=True,
    ),
    Behaviour(
        "lean_back",
        "leans back",
        "lean back",
        "shifts its weight onto its hind legs and tips its nose up",
        2.5,
        ("lean back", "sit back"),
    ),
    Behaviour(
        "paw_tap",
        "taps its {side} front paw on the floor",
        "tap your {side} paw",
        "lifts the {side} front paw a little and taps it on the floor several times",
        2.0,
        ("tap",),
        sided=True,
        repeatable=True,
    ),
    Behaviour(
        "kick_back",
        "kicks back with its {side} hind leg",
        "kick back with your {side} hind leg",
        "extends the {side} hind leg backwards in a quick kick",
        2.0,
        ("kick",),
        sided=True,
        repeatable=True,
    ),
    Behaviour(
        "push_up",
        "does push-ups with its front legs",
        "do push-ups",
        "bends its front legs to lower its chest toward the floor and pushes back up",
        2.5,
        ("push-up", "push up", "pushup"),
        repeatable=True,
    ),
    Behaviour(
        "trot_in_place",
        "trots in place",
        "trot in place",
        "lifts diagonal leg pairs in a brisk trot rhythm while staying on the spot",
        3.0,
        ("trot", "jog"),
        repeatable=True,
        gait=True,
    ),
    Behaviour(
        "twist",
        "twists its body",
        "twist",
        "rotates its body left and right around the vertical axis with the feet planted",
        2.5,
        ("twist",),
        repeatable=True,
    ),
    Behaviour(
        "greet",
        "greets with a bow and a wave of its {side} paw",
        "say hello",
        "dips its chest in a small bow, then lifts the {side} front paw in a wave",
        3.5,
        ("greet", "hello", "say hi"),
        sided=True,
    ),
    Behaviour(
        "head_bang",
        "headbangs to a beat",
        "headbang",
        "nods its front body down and up rapidly and rhythmically",
        2.0,
        ("headbang", "head bang", "rock out"),
        repeatable=True,
    ),
    Behaviour(
        "stretch_leg",
        "stretches its {side} hind leg back",
        "stretch your {side} hind leg",
        "extends the {side} hind leg far backwards and holds it, then returns",
        3.0,
        ("stretch leg", "leg stretch"),
        sided=True,
    ),
    Behaviour(
        "lower_front",
        "lowers its front end",
        "lower your front",
        "bends its front legs so its chest sinks while its hind legs stay straight",
        2.5,
        ("lower front", "kneel"),
    ),
    Behaviour(
        "prance",
        "prances with high steps",
        "prance",
        "lifts each front leg high in turn with a springy, proud rhythm",
        3.0,
        ("prance",),
        repeatable=True,
    ),
)

BY_NAME: dict[str, Behaviour] = {b.name: b for b in VOCABULARY}
assert len(BY_NAME) == len(VOCABULARY), "behaviour names must be unique"
