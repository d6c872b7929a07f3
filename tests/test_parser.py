"""parse_plan: what real models write, every error with its exact text, lenient mode, and properties."""

from __future__ import annotations

import pickle
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from progress_monitor._actions import ActionDecoder
from progress_monitor._errors import PlanParseError
from progress_monitor._formatter import format_plan
from progress_monitor._parser import MAX_TEXT_LENGTH, parse_plan
from progress_monitor._plan import MAX_DESCRIPTION_LENGTH, MAX_TRAJECTORY_POINTS, Plan, Point, Subtask
from strategies import answer_texts, plans, whitespace_runs

DEPTH = "".join(f"<DEPTH_{k}>" for k in range(100))
SPR = (
    f"The depth map of the first image is <DEPTH_START>{DEPTH}<DEPTH_END>. The number of subtasks is 2. "
    "The subtask goals are: pick up the black bowl at [82, 146] and place it on the plate at [178, 89]. "
    "The trajectory of the end effector in the first image is [[128, 68], [92, 109]]. Based on these "
    "information, along with other images from different camera views as additional information, the "
    "action that the robot should take is [[0.1, -0.2, 0.0, 0.0, 0.0, 0.0, 1.0]]."
)
MOLMOACT = (
    f"The depth map of the first image is <DEPTH_START>{DEPTH}<DEPTH_END>. The trajectory of the\n"
    "end effector in the first image is [[242, 115], [140, 77], [94, 58], [140, 44], [153, 26]]. Based on\n"
    "these information, along with other images from different camera views as additional information,\n"
    "the action that the robot should take is [[ĠĊ, ĠĠ, Ċ, ĠĊ, ĠĠ, Ċ, ĠĊ]]."
)
BOWL = Subtask("pick up the black bowl", Point(82, 146))
PLATE = Subtask("place it on the plate", Point(178, 89))
ACT = "the action that the robot should take is"
TOKENS = {"ĠĊ": 0, "ĠĠ": 127, "Ċ": 254}


def g(description: str | None, x: int, y: int) -> Subtask:
    return Subtask(description, Point(x, y))


def test_full_spr_answer():
    plan = parse_plan(SPR)
    assert plan == Plan(
        count=2,
        subtasks=(BOWL, PLATE),
        trajectory=(Point(128, 68), Point(92, 109)),
        depth=tuple(range(100)),
        actions=((0.1, -0.2, 0.0, 0.0, 0.0, 0.0, 1.0),),
    )
    assert plan.present == {"depth", "count", "subtasks", "trajectory", "actions"}
    assert plan.problems == ()


def test_molmoact_answer_with_token_actions():
    decoder = ActionDecoder(token_to_bin=TOKENS.__getitem__)
    plan = parse_plan(MOLMOACT, action_decoder=decoder)
    assert plan.count is None
    assert plan.subtasks is None
    assert plan.trajectory == (Point(242, 115), Point(140, 77), Point(94, 58), Point(140, 44), Point(153, 26))
    assert plan.depth == tuple(range(100))
    low, mid, high = (decoder.decode_bins([b])[0] for b in (0, 127, 254))
    assert plan.actions == ((low, mid, high, low, mid, high, low),)


def test_molmoact_tokens_without_a_decoder():
    message = "the actions are tokens ('ĠĊ'); pass an action_decoder to decode them"
    with pytest.raises(PlanParseError, match=re.escape(message)) as info:
        parse_plan(MOLMOACT)
    assert info.value.field == "actions"
    assert MOLMOACT[info.value.position :].startswith("ĠĊ, ĠĠ")
    lenient = parse_plan(MOLMOACT, strict=False)
    assert lenient.actions is None
    assert lenient.trajectory is not None
    assert len(lenient.problems) == 1
    assert lenient.problems[0].startswith(f"actions: {message} (at character ")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # counts
        ("The number of subtasks is 0.", Plan(count=0)),
        ("the NUMBER of remaining subtasks is 3", Plan(count=3)),
        ("The number of subtask is 1.", Plan(count=1)),
        ("The number\n of   subtasks\tis\n 64.", Plan(count=64)),
        ("The number of subtasks is +2, so", Plan(count=2)),
        # descriptive goals and their separators
        ("The subtask goals are: open the drawer at [1, 2].", Plan(subtasks=(g("open the drawer", 1, 2),))),
        (
            "The subtask goals are: a at [1, 2], b at [3, 4] and c at [5, 6].",
            Plan(subtasks=(g("a", 1, 2), g("b", 3, 4), g("c", 5, 6))),
        ),
        (
            "The subtask goals are: a at [1, 2], b at [3, 4], and c at [5, 6].",
            Plan(subtasks=(g("a", 1, 2), g("b", 3, 4), g("c", 5, 6))),
        ),
        (
            "The subtask goals are: a at [1, 2]; b at [3, 4]; and c at [5, 6].",
            Plan(subtasks=(g("a", 1, 2), g("b", 3, 4), g("c", 5, 6))),
        ),
        ("The subtask goals are: a at [1, 2] AND b AT [3,4]", Plan(subtasks=(g("a", 1, 2), g("b", 3, 4)))),
        ("THE SUBTASK GOALS ARE a at[1,2] .", Plan(subtasks=(g("a", 1, 2),))),
        (
            "The subtask goals are:\n  pick up\n the bowl   at\n[ 1 ,\n 2 ]\n.",
            Plan(subtasks=(g("pick up the bowl", 1, 2),)),
        ),
        # descriptions with punctuation the public parser cannot read
        (
            "The subtask goals are: pick up the bowl, the black one. at [1, 2] and "
            "put item [A] in it at [3, 4].",
            Plan(subtasks=(g("pick up the bowl, the black one.", 1, 2), g("put item [A] in it", 3, 4))),
        ),
        ("The subtask goals are: look at at [1, 2].", Plan(subtasks=(g("look at", 1, 2),))),
        ("The subtask goals are: go to the flat at [1, 2].", Plan(subtasks=(g("go to the flat", 1, 2),))),
        (
            "The subtask goals are: a at [1, 2] and android at [3, 4].",
            Plan(subtasks=(g("a", 1, 2), g("android", 3, 4))),
        ),
        ("The subtask goals are: move [1, 2, 3] at [1, 2].", Plan(subtasks=(g("move [1, 2, 3]", 1, 2),))),
        (
            "The subtask goals are: the trajectory of the end effector is it at [1, 2]. "
            "The trajectory of the end effector is [[5, 6]].",
            Plan(subtasks=(g("the trajectory of the end effector is it", 1, 2),), trajectory=(Point(5, 6),)),
        ),
        # the list ends at a period, the end of the text or the next phrase
        ("The subtask goals are: a at [1, 2]", Plan(subtasks=(g("a", 1, 2),))),
        (
            "The subtask goals are: a at [1, 2] The number of subtasks is 1.",
            Plan(count=1, subtasks=(g("a", 1, 2),)),
        ),
        # empty goal lists
        ("The number of subtasks is 0. The subtask goals are: .", Plan(count=0, subtasks=())),
        ("The subtask goals are:", Plan(subtasks=())),
        ("The positions of subtask goals are [].", Plan(subtasks=())),
        # points-only goals
        (
            "The positions of subtask goals are [[82, 146], [178, 89]].",
            Plan(subtasks=(g(None, 82, 146), g(None, 178, 89))),
        ),
        ("the positions of the subtask goals are: [[0,255]]", Plan(subtasks=(g(None, 0, 255),))),
        # trajectories
        ("The trajectory of the end effector is [[1, 2]].", Plan(trajectory=(Point(1, 2),))),
        ("The trajectory of the end effector in the first image is [ ].", Plan(trajectory=())),
        (
            "the trajectory of the\nend effector in the first image is\n[[0, 0],\n [255, 255]]",
            Plan(trajectory=((0, 0), (255, 255))),
        ),
        # depth
        ("<DEPTH_START><DEPTH_1><DEPTH_END>", Plan(depth=(1,))),
        ("The depth map of the first image is <DEPTH_START><DEPTH_END>.", Plan(depth=())),
        ("The depth map is <depth_start> <depth_0>\n<DEPTH_127> <Depth_End>", Plan(depth=(0, 127))),
        ("<DEPTH_START><DEPTH_007><DEPTH_END>", Plan(depth=(7,))),
        # actions
        (
            f"{ACT} [[0.5, -1], [1e-05, .5], [+2., -0.0]]",
            Plan(actions=((0.5, -1.0), (1e-05, 0.5), (2.0, -0.0))),
        ),
        (f"{ACT} [0.25, 1.5E+3, -7]", Plan(actions=((0.25, 1500.0, -7.0),))),
        (f"{ACT} []", Plan(actions=())),
        (f"{ACT} [[], []]", Plan(actions=((), ()))),
        (f"{ACT}\n[[ 1 ,\n 2 ]\n,[3,4]]", Plan(actions=((1.0, 2.0), (3.0, 4.0)))),
        # other text is ignored
        ("Sure! The number of subtasks is 2. Hope this helps.", Plan(count=2)),
    ],
)
def test_reads(text, expected):
    plan = parse_plan(text)
    assert plan == expected
    assert plan.present == expected.present
    assert parse_plan(text, strict=False) == expected


@pytest.mark.parametrize(
    ("text", "field", "message", "at"),
    [
        ("", "text", "the answer is empty", 0),
        (" \n\t ", "text", "the answer is empty", 0),
        (
            "Hello there.",
            "text",
            "found none of the known phrases (depth map, number of subtasks, "
            "subtask goals, trajectory, action)",
            0,
        ),
        # count
        ("The number of subtasks is two.", "count", "expected an integer", 26),
        ("The number of subtasks is -1.", "count", "must be in [0, 64], actual value: -1", 26),
        ("The number of subtasks is 65.", "count", "must be in [0, 64], actual value: 65", 26),
        ("The number of subtasks is 2.5.", "count", "expected an integer", 26),
        ("The number of subtasks is 3x.", "count", "expected an integer", 26),
        (
            "The number of subtasks is " + "9" * 30,
            "count",
            "must be in [0, 64], actual value: 99999999999999999999...",
            26,
        ),
        (
            "The number of subtasks is 1. The number of subtasks is 2.",
            "count",
            "appears more than once (first at character 0)",
            29,
        ),
        # goals
        (
            "The subtask goals are: pick up the bowl.",
            "subtasks",
            "expected a goal '<description> at [x, y]'",
            23,
        ),
        ("The subtask goals are: pick up [1, 2].", "subtasks", "expected 'at' before the goal point", 31),
        ("The subtask goals are: the flat[1, 2].", "subtasks", "expected 'at' before the goal point", 31),
        ("The subtask goals are: at [1, 2].", "subtasks", "subtask description must not be empty: ''", 23),
        (
            "The subtask goals are: a at [1, 2] and and b at [3, 4].",
            "subtasks",
            "subtask description must not start with a list separator (',', '.', ';', ':' or 'and'): 'and b'",
            39,
        ),
        (
            "The subtask goals are: a at [1, 2], , b at [3, 4].",
            "subtasks",
            "subtask description must not start with a list separator (',', '.', ';', ':' or 'and'): ', b'",
            36,
        ),
        (
            "The subtask goals are: a [5, 6] b at [1, 2].",
            "subtasks",
            "expected 'at' before the goal point",
            25,
        ),
        (
            "The subtask goals are: a at [1, 2] b at [3, 4].",
            "subtasks",
            "expected ',', 'and' or '.' after the goal point",
            35,
        ),
        ("The subtask goals are: a at [256, 2].", "subtasks", "x must be in [0, 255], actual value: 256", 29),
        ("The subtask goals are: a at [1, -2].", "subtasks", "y must be in [0, 255], actual value: -2", 32),
        (
            f"The subtask goals are: {'x' * (MAX_DESCRIPTION_LENGTH + 1)} at [1, 2].",
            "subtasks",
            f"subtask description must be at most 300 characters, actual length: 301: {'x' * 301!r}",
            23,
        ),
        (
            "The subtask goals are: a at [1, 2]. The positions of subtask goals are [[1, 2]].",
            "subtasks",
            "appears more than once (first at character 0)",
            36,
        ),
        (
            "The positions of subtask goals are [[1, 2], [3]].",
            "subtasks",
            "expected a list of [x, y] points",
            44,
        ),
        (
            "The positions of subtask goals are [[1, 2] [3, 4]].",
            "subtasks",
            "expected a list of [x, y] points",
            43,
        ),
        ("The positions of subtask goals are none.", "subtasks", "expected a list of [x, y] points", 35),
        (
            "The positions of subtask goals are [[1, 2], [300, 4]].",
            "subtasks",
            "x must be in [0, 255], actual value: 300",
            45,
        ),
        # trajectory
        (
            "The trajectory of the end effector is [[1, 2], [3, 4]",
            "trajectory",
            "expected a list of [x, y] points",
            53,
        ),
        (
            "The trajectory of the end effector is [[1.5, 2]].",
            "trajectory",
            "expected a list of [x, y] points",
            39,
        ),
        (
            "The trajectory of the end effector is [1, 2].",
            "trajectory",
            "expected a list of [x, y] points",
            39,
        ),
        (
            "The trajectory of the end effector is [[1, 2],].",
            "trajectory",
            "expected a list of [x, y] points",
            46,
        ),
        (
            "The trajectory of the end effector is [[1, 999999999999]].",
            "trajectory",
            "y must be in [0, 255], actual value: 999999999999",
            43,
        ),
        (
            "The trajectory of the end effector is " + str([[1, 1]] * (MAX_TRAJECTORY_POINTS + 1)),
            "trajectory",
            "a trajectory must have at most 32 points, actual length: 33",
            38,
        ),
        # depth
        ("The depth map of the first image is <DEPTH_1><DEPTH_END>.", "depth", "expected <DEPTH_START>", 36),
        (
            "<DEPTH_START><DEPTH_1><DEPTH_128><DEPTH_END>",
            "depth",
            "a depth code must be in [0, 127], actual value: 128",
            29,
        ),
        ("<DEPTH_START><DEPTH_1><DEPTH_-1><DEPTH_END>", "depth", "expected <DEPTH_k> or <DEPTH_END>", 22),
        ("<DEPTH_START><DEPTH_1><DEPTH_2>", "depth", "missing <DEPTH_END>", 31),
        ("<DEPTH_START><DEPTH_1> junk <DEPTH_END>", "depth", "expected <DEPTH_k> or <DEPTH_END>", 23),
        (
            "<DEPTH_START><DEPTH_END> <DEPTH_START><DEPTH_END>",
            "depth",
            "appears more than once (first at character 0)",
            25,
        ),
        # actions
        (f"{ACT} nothing", "actions", "expected '[' to open the action list", 41),
        (
            f"{ACT} [[1, 2], [3]]",
            "actions",
            "action rows must all have the same length, actual lengths: [1, 2]",
            50,
        ),
        (f"{ACT} [[1, nan]]", "actions", "actions[0][1] must be finite, actual value: nan", 42),
        (f"{ACT} [[1], [-inf]]", "actions", "actions[1][0] must be finite, actual value: -inf", 47),
        (f"{ACT} [[1e999]]", "actions", "actions[0][0] must be finite, actual value: inf", 42),
        (f"{ACT} [[1, 2]", "actions", "expected ',' or ']' after an action", 48),
        (f"{ACT} [[1, 2] [3, 4]]", "actions", "expected ',' or ']' after an action", 49),
        (f"{ACT} [[1,, 2]]", "actions", "expected an action value or token", 45),
        (f"{ACT} [[1 2]]", "actions", "expected ',' or ']' after an action value", 45),
        (f"{ACT} [[[1]]]", "actions", "expected an action value or token", 43),
        (f"{ACT} [[1], 2]", "actions", "expected '[' to open an action", 47),
        (f"{ACT} [['unterminated]]", "actions", "expected an action value or token", 43),
        (
            f"{ACT} [[0.1, 'x']]",
            "actions",
            "the actions are tokens ('x'); pass an action_decoder to decode them",
            49,
        ),
    ],
)
def test_errors(text, field, message, at):
    with pytest.raises(PlanParseError, match=re.escape(message)) as info:
        parse_plan(text)
    err = info.value
    assert (err.field, err.detail, err.position, err.text) == (field, message, at, text)
    assert str(err) == f"{field}: {message} (at character {at}: {err.snippet!r})"
    lenient = parse_plan(text, strict=False)
    assert lenient.problems[-1] == str(err)
    if field != "text":
        assert getattr(lenient, field) is None or "more than once" in message


@pytest.mark.parametrize(
    ("value", "type_name"), [(b"The number of subtasks is 1.", "bytes"), (None, "NoneType"), (3, "int")]
)
def test_non_str_answers(value, type_name):
    message = f"the answer must be a str, actual type: {type_name}"
    with pytest.raises(PlanParseError, match=re.escape(message)) as info:
        parse_plan(value)
    assert (info.value.field, info.value.text, info.value.position) == ("text", "", 0)
    plan = parse_plan(value, strict=False)
    assert plan == Plan()
    assert plan.problems == (f"text: {message} (at character 0: '')",)


@pytest.mark.parametrize(
    ("extra", "ok"), [(-1, True), (0, True), (1, False)], ids=["one-short", "exactly-full", "one-over"]
)
def test_text_length_limit(extra, ok):
    base = "The number of subtasks is 1."
    text = base + " " * (MAX_TEXT_LENGTH - len(base) + extra)
    if ok:
        assert parse_plan(text) == Plan(count=1)
        return
    message = f"the answer must be at most 65536 characters, actual length: {MAX_TEXT_LENGTH + 1}"
    with pytest.raises(PlanParseError, match=re.escape(message)):
        parse_plan(text)
    assert parse_plan(text, strict=False).problems[0].startswith(f"text: {message}")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("The number of subtasks is 64.", Plan(count=64)),
        (
            "The trajectory of the end effector is [[0, 255], [255, 0]].",
            Plan(trajectory=((0, 255), (255, 0))),
        ),
        ("<DEPTH_START><DEPTH_0><DEPTH_127><DEPTH_END>", Plan(depth=(0, 127))),
        (
            "The trajectory of the end effector is " + str([[1, 1]] * MAX_TRAJECTORY_POINTS),
            Plan(trajectory=((1, 1),) * MAX_TRAJECTORY_POINTS),
        ),
        (
            f"The subtask goals are: {'x' * MAX_DESCRIPTION_LENGTH} at [1, 2].",
            Plan(subtasks=(g("x" * MAX_DESCRIPTION_LENGTH, 1, 2),)),
        ),
    ],
)
def test_largest_accepted_values(text, expected):
    assert parse_plan(text) == expected


def test_lenient_keeps_what_it_can_read():
    text = SPR.replace("is 2.", "is lots.").replace("[92, 109]", "[92, 999]")
    plan = parse_plan(text, strict=False)
    assert plan.count is None
    assert plan.trajectory is None
    assert plan.subtasks == (BOWL, PLATE)
    assert plan.depth == tuple(range(100))
    assert plan.actions is not None
    assert [p.split(":")[0] for p in plan.problems] == ["count", "trajectory"]


def test_lenient_keeps_the_first_of_repeated_fields():
    plan = parse_plan("The number of subtasks is 1. The number of subtasks is 2.", strict=False)
    assert plan.count == 1
    assert plan.problems == (
        "count: appears more than once (first at character 0) (at character 29: "
        "'umber of subtasks is 1. The number of subtasks i')",
    )


def test_lenient_reads_the_fields_after_a_broken_goal_list():
    text = "The subtask goals are: pick up the bowl. The trajectory of the end effector is [[1, 2]]."
    plan = parse_plan(text, strict=False)
    assert plan.subtasks is None
    assert plan.trajectory == (Point(1, 2),)
    assert plan.problems[0].startswith("subtasks: expected 'at' before the goal point")


def test_parse_errors_pickle():
    with pytest.raises(PlanParseError) as info:
        parse_plan("The number of subtasks is 99.")
    copy = pickle.loads(pickle.dumps(info.value))
    assert (copy.field, copy.detail, copy.position, copy.text) == (
        "count",
        info.value.detail,
        26,
        info.value.text,
    )


def test_decoder_errors_point_at_the_token():
    decoder = ActionDecoder(token_to_bin=TOKENS.__getitem__)
    text = f"{ACT} [['ĠĊ', \"??\"]]"
    with pytest.raises(
        PlanParseError, match=re.escape("token_to_bin failed on action token '??': KeyError('??')")
    ) as info:
        parse_plan(text, action_decoder=decoder)
    assert text[info.value.position :].startswith('??"]]')


def test_decoder_width_errors_point_at_the_row():
    decoder = ActionDecoder(token_to_bin=TOKENS.__getitem__, q01=(0.0, 0.0), q99=(1.0, 1.0))
    text = f"{ACT} [[ĠĊ, ĠĊ], [ĠĊ]]"
    message = "an action must have 2 values (the length of q01), actual length: 1"
    with pytest.raises(PlanParseError, match=re.escape(message)) as info:
        parse_plan(text, action_decoder=decoder)
    assert text[info.value.position :] == "[ĠĊ]]"


def test_mixed_numbers_and_tokens_all_go_to_the_decoder():
    decoder = ActionDecoder(token_to_bin=int)
    plan = parse_plan(f"{ACT} [['0', 254], [127, '127']]", action_decoder=decoder)
    assert plan.actions == (decoder.decode_bins([0, 254]), decoder.decode_bins([127, 127]))


def test_numbers_do_not_need_the_decoder():
    decoder = ActionDecoder(token_to_bin=int)
    assert parse_plan(f"{ACT} [[0.5]]", action_decoder=decoder).actions == ((0.5,),)


def test_parsing_is_pure():
    first, second = parse_plan(SPR), parse_plan(SPR)
    assert first == second
    assert first is not second
    assert hash(first.trajectory) == hash(second.trajectory)


ADVERSARIAL = [
    "[" * MAX_TEXT_LENGTH,
    "The subtask goals are: " + "a " * 32000,
    "The subtask goals are: " + "a at [1, 2], " * 5000,
    "The subtask goals are: " + " " * 65000 + "x",
    "The " + " " * 65000 + "number",
    "the " * 16000,
    "<DEPTH_START>" + "<DEPTH_1>" * 7000,
    "<DEPTH_START>" + "<DEPTH_" + "1" * 65000,
    "The number of subtasks is " + "9" * 65000,
    "The trajectory of the end effector is [" + "[1, 2], " * 8000,
    "The trajectory of the end effector is [[" + "1" * 65000,
    f"{ACT} [[" + "1, " * 21000,
    f"{ACT} [[" + "ä, " * 21000 + "]]",
    f"{ACT} [['" + "x" * 65000,
    f"{ACT} [" + "[1], " * 13000,
    "[" + "1, " * 21000 + "]" + " at" * 100,
]


@pytest.mark.parametrize("text", ADVERSARIAL, ids=range(len(ADVERSARIAL)))
def test_adversarial_input_is_handled(text):
    assert len(text) <= MAX_TEXT_LENGTH
    with pytest.raises(PlanParseError) as info:
        parse_plan(text)
    assert info.value.text == text
    assert parse_plan(text, strict=False).problems


@given(st.one_of(st.text(), answer_texts()))
def test_strict_raises_only_parse_errors_and_lenient_never(text):
    error: PlanParseError | None = None
    try:
        strict: Plan | None = parse_plan(text)
    except PlanParseError as err:
        error, strict = err, None
    if error is not None:
        assert error.field in {"text", "depth", "count", "subtasks", "trajectory", "actions"}
        assert 0 <= error.position <= len(text)
    lenient = parse_plan(text, strict=False)
    if strict is not None:
        assert lenient == strict
        assert lenient.problems == ()
    else:
        assert lenient.problems


@given(st.binary() | st.none() | st.integers() | st.lists(st.text()))
def test_any_non_str_value(value):
    with pytest.raises(PlanParseError):
        parse_plan(value)
    assert parse_plan(value, strict=False).problems


@given(plans(min_fields=1), st.lists(whitespace_runs(), min_size=1))
def test_any_whitespace_where_the_canonical_text_has_a_space(plan, runs):
    first, *rest = format_plan(plan).split(" ")
    text = first + "".join(runs[i % len(runs)] + part for i, part in enumerate(rest))
    assert parse_plan(text) == plan
