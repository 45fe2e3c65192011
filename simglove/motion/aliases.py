"""Joint-name conventions of common BVH sources, mapped to skeleton roles (glossary: *role*).

One table, :data:`CONVENTIONS`, says for every convention which joint name plays which role
(:data:`simglove.canonical.ROLES`). Names compare case-insensitively, without a namespace prefix
(``mixamorig:``, ``mixamorig1_``, ``anything:``). One name can mean different things in different
conventions -- ``LeftShoulder`` is the clavicle in CMU and Mixamo but the upper arm in Poser -- so
the convention is detected from the whole name list first (:func:`detect_convention`), and only
then are names mapped (:func:`resolve_roles`).

Role meanings: ``pelvis`` the root hips joint; ``spine_base`` the first spine joint above it;
``chest`` the last spine joint, the one neck and collars hang from; ``{side}_hip`` the thigh joint
at the hip centre; ``{side}_collar`` the clavicle; ``{side}_shoulder`` the upper-arm joint at the
shoulder centre; ``{side}_toe`` the toe base.

Exports (:func:`export_names`) use CMU names for roles, so an exported file is itself a
CMU-convention file and exporting a CMU clip keeps its names.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from simglove.canonical import REQUIRED_ROLES, ROLES, SIDES
from simglove.errors import SkeletonError, unknown_choice
from simglove.motion.skeleton import Skeleton

#: Side spellings used in name templates: ``{Side}`` Left/Right, ``{S}`` L/R, ``{s}`` l/r.
_SIDE_SPELLING = {"left": {"Side": "Left", "S": "L", "s": "l"},
                  "right": {"Side": "Right", "S": "R", "s": "r"}}
_SIDED_ROLES = ("hip", "knee", "ankle", "toe", "collar", "shoulder", "elbow", "wrist")
_CENTRAL_ROLES = ("pelvis", "spine_base", "chest", "neck", "head")

#: convention -> {"roles": {role or sided role: candidate names}, "extra": other known names,
#: "prefix": regex of a name prefix typical of the convention}. The first candidate present wins.
CONVENTIONS: Mapping[str, Mapping[str, object]] = {
    "cmu": {
        "roles": {
            "pelvis": ("Hips",), "spine_base": ("LowerBack",), "chest": ("Spine1",),
            "neck": ("Neck",), "head": ("Head",),
            "hip": ("{Side}UpLeg",), "knee": ("{Side}Leg",), "ankle": ("{Side}Foot",),
            "toe": ("{Side}ToeBase",), "collar": ("{Side}Shoulder",), "shoulder": ("{Side}Arm",),
            "elbow": ("{Side}ForeArm",), "wrist": ("{Side}Hand",),
        },
        "extra": ("{S}HipJoint", "Spine", "Neck1", "{Side}FingerBase", "{Side}HandIndex1",
                  "{S}Thumb"),
    },
    "sfu": {
        "roles": {
            "pelvis": ("Hips",), "spine_base": ("Spine",), "chest": ("Spine1",),
            "neck": ("Neck",), "head": ("Head",),
            "hip": ("{Side}UpLeg",), "knee": ("{Side}Leg",), "ankle": ("{Side}Foot",),
            "toe": ("{Side}ToeBase",), "collar": ("{Side}Shoulder",), "shoulder": ("{Side}Arm",),
            "elbow": ("{Side}ForeArm",), "wrist": ("{Side}Hand",),
        },
        "extra": ("{Side}HandThumb", "{S}_Wrist_End"),
    },
    "mixamo": {
        "roles": {
            "pelvis": ("Hips",), "spine_base": ("Spine",), "chest": ("Spine2",),
            "neck": ("Neck",), "head": ("Head",),
            "hip": ("{Side}UpLeg",), "knee": ("{Side}Leg",), "ankle": ("{Side}Foot",),
            "toe": ("{Side}ToeBase",), "collar": ("{Side}Shoulder",), "shoulder": ("{Side}Arm",),
            "elbow": ("{Side}ForeArm",), "wrist": ("{Side}Hand",),
        },
        "extra": ("Spine1", "HeadTop_End", "{Side}Toe_End",
                  *(f"{{Side}}Hand{f}{i}" for f in ("Thumb", "Index", "Middle", "Ring", "Pinky")
                    for i in range(1, 5))),
        "prefix": r"mixamorig\d*[:_]",
    },
    "lafan1": {
        "roles": {
            "pelvis": ("Hips",), "spine_base": ("Spine",), "chest": ("Spine2",),
            "neck": ("Neck",), "head": ("Head",),
            "hip": ("{Side}UpLeg",), "knee": ("{Side}Leg",), "ankle": ("{Side}Foot",),
            "toe": ("{Side}Toe",), "collar": ("{Side}Shoulder",), "shoulder": ("{Side}Arm",),
            "elbow": ("{Side}ForeArm",), "wrist": ("{Side}Hand",),
        },
        "extra": ("Spine1",),
    },
    "poser": {  # Poser BVH, and the all-lowercase "DAZ-friendly" variant (lshoulder = upper arm)
        "roles": {
            "pelvis": ("Hip",), "spine_base": ("Abdomen",), "chest": ("Chest",),
            "neck": ("Neck",), "head": ("Head",),
            "hip": ("{Side}Hip", "{s}Hip"), "knee": ("{Side}Knee", "{s}Knee"),
            "ankle": ("{Side}Ankle", "{s}Foot"), "toe": ("{Side}Toe", "{s}Toe"),
            "collar": ("{Side}Collar", "{s}Collar"), "shoulder": ("{Side}Shoulder", "{s}Shoulder"),
            "elbow": ("{Side}Elbow", "{s}Elbow"), "wrist": ("{Side}Wrist", "{s}Hand"),
        },
        "extra": ("{s}Buttock", "{Side}Buttock", "LeftEye", "RightEye"),
    },
    "daz": {  # DAZ Studio BVH (Genesis 1/2 names, and Genesis 3/8 bend bones)
        "roles": {
            "pelvis": ("hip",), "spine_base": ("abdomen", "abdomenLower"),
            "chest": ("chest", "chestUpper"), "neck": ("neck", "neckLower"), "head": ("head",),
            "hip": ("{s}Thigh", "{s}ThighBend"), "knee": ("{s}Shin",), "ankle": ("{s}Foot",),
            "toe": ("{s}Toe",), "collar": ("{s}Collar",), "shoulder": ("{s}Shldr", "{s}ShldrBend"),
            "elbow": ("{s}ForeArm", "{s}ForearmBend"), "wrist": ("{s}Hand",),
        },
        "extra": ("pelvis", "abdomenUpper", "chestLower", "neckUpper", "{s}Buttock",
                  "{s}ShldrTwist", "{s}ForearmTwist", "{s}ThighTwist", "{s}Metatarsals"),
    },
}

#: Names written for each role by :func:`export_names` (CMU's, so exports read back as ``cmu``).
EXPORT_CONVENTION = "cmu"
#: CMU's spine, top down (chest first), and the name of joints between neck and head.
_CMU_SPINE = ("Spine1", "Spine", "LowerBack")
_NECK_FILLER = "Neck1"
#: A convention fits when its names resolve at least this many required roles.
_MIN_REQUIRED = 8


@dataclass(frozen=True)
class _Compiled:
    roles: dict[str, tuple[str, ...]]  # role -> lower-case candidate keys, first wins
    known: frozenset[str]  # every lower-case key the convention uses
    prefix: re.Pattern[str] | None


def _expand(template: str, side: str) -> str:
    return template.format(**_SIDE_SPELLING[side])


def _compile(spec: Mapping[str, object]) -> _Compiled:
    table: Mapping[str, tuple[str, ...]] = spec["roles"]  # type: ignore[assignment]
    roles: dict[str, tuple[str, ...]] = {}
    for role in _CENTRAL_ROLES:
        roles[role] = tuple(n.lower() for n in table[role])
    for side in SIDES:
        for part in _SIDED_ROLES:
            roles[f"{side}_{part}"] = tuple(_expand(n, side).lower() for n in table[part])
    extra = {_expand(n, s).lower() for n in spec.get("extra", ()) for s in SIDES}  # type: ignore[union-attr]
    known = frozenset(extra | {k for keys in roles.values() for k in keys})
    prefix = spec.get("prefix")
    return _Compiled(roles, known, re.compile(prefix, re.IGNORECASE) if prefix else None)


_COMPILED: dict[str, _Compiled] = {name: _compile(spec) for name, spec in CONVENTIONS.items()}
_ANY_PREFIX = re.compile(r"^(mixamorig\d*[:_]|.*[:|])", re.IGNORECASE)
if set(_COMPILED["cmu"].roles) != set(ROLES):
    raise RuntimeError("aliases table and canonical.ROLES disagree")  # import-time table check


def _key(name: str) -> str:
    """Lower-case name without namespace prefix: ``mixamorig:LeftArm`` -> ``leftarm``."""
    return _ANY_PREFIX.sub("", name).lower()


def strip_prefix(name: str) -> str:
    """``name`` without a namespace prefix (``mixamorig:``, ``ns:``), case kept."""
    return _ANY_PREFIX.sub("", name)


def _required_hits(conv: _Compiled, keys: set[str]) -> int:
    return sum(any(k in keys for k in conv.roles[r]) for r in REQUIRED_ROLES)


def detect_convention(names: Iterable[str]) -> str:
    """The naming convention of a joint-name list (a key of :data:`CONVENTIONS`).

    The winner matches the most known names (role names and the convention's other joints), ties
    broken by required roles resolved, then table order. A name prefix typical of one convention
    (``mixamorig:``) decides outright when that convention fits.

    Raises:
        SkeletonError: no convention resolves enough required roles; the message lists them.
    """
    names = list(names)
    keys = {_key(n) for n in names}
    fits = {c: conv for c, conv in _COMPILED.items() if _required_hits(conv, keys) >= _MIN_REQUIRED}
    for c, conv in fits.items():
        if conv.prefix is not None and any(conv.prefix.match(n) for n in names):
            return c
    if not fits:
        shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
        raise SkeletonError(
            f"no known joint-name convention fits the joints ({shown}); "
            f"known conventions: {', '.join(CONVENTIONS)}"
        )
    order = list(_COMPILED)
    return max(fits, key=lambda c: (len(keys & fits[c].known), _required_hits(fits[c], keys),
                                    -order.index(c)))


def find_roles(skeleton: Skeleton, convention: str | None = None) -> dict[str, int]:
    """Role -> joint index for the roles present (required or not); no completeness check.

    Names are looked up in ``convention`` (detected when ``None``). Structural fallbacks fill roles
    a convention names differently: ``chest`` is the neck's (else the collars'/head's) parent, and
    ``spine_base`` the pelvis child on the way to the chest. Each joint gets at most one role.
    """
    conv_name = convention if convention is not None else detect_convention(skeleton.names)
    if conv_name not in _COMPILED:
        raise SkeletonError(unknown_choice("convention", conv_name, CONVENTIONS))
    conv = _COMPILED[conv_name]
    index: dict[str, int] = {}
    for j, n in enumerate(skeleton.names):
        index.setdefault(_key(n), j)
    roles: dict[str, int] = {}
    taken: set[int] = set()
    for role in ROLES:
        for k in conv.roles[role]:
            j = index.get(k)
            if j is not None and j not in taken:
                roles[role] = j
                taken.add(j)
                break
    parents = skeleton.parents
    if "chest" not in roles:
        for child in ("neck", "left_collar", "right_collar", "head"):
            if child in roles and parents[roles[child]] >= 0:
                p = int(parents[roles[child]])
                if p not in taken and p != roles.get("pelvis"):
                    roles["chest"] = p
                    taken.add(p)
                break
    if "spine_base" not in roles and "chest" in roles and "pelvis" in roles:
        j = roles["chest"]
        while parents[j] >= 0 and parents[j] != roles["pelvis"]:
            j = int(parents[j])
        if parents[j] == roles["pelvis"] and j not in taken:
            roles["spine_base"] = j
    return {r: roles[r] for r in ROLES if r in roles}


def resolve_roles(skeleton: Skeleton, convention: str | None = None) -> dict[str, int]:
    """Role -> joint index, with every role of :data:`~simglove.canonical.REQUIRED_ROLES` present.

    Raises:
        SkeletonError: no convention fits, or required roles are missing (message names them and
            the detected convention).
    """
    conv = convention if convention is not None else detect_convention(skeleton.names)
    roles = find_roles(skeleton, conv)
    missing = [r for r in REQUIRED_ROLES if r not in roles]
    if missing:
        comp = _COMPILED.get(conv) if isinstance(conv, str) else None
        looked = ("; ".join(f"{r}: none of {', '.join(comp.roles[r])}" for r in missing) if comp
                  else ", ".join(missing))
        raise SkeletonError(f"the skeleton (its joint names read as the {conv!r} convention) has no joint "
                            f"for {looked} (joint names are matched case-insensitively; rename the joint "
                            f"in the BVH)")
    return roles


def role_of(name: str, convention: str) -> str | None:
    """The role ``name`` plays in ``convention`` by name alone, or ``None``."""
    if convention not in _COMPILED:
        raise SkeletonError(unknown_choice("convention", convention, CONVENTIONS))
    k = _key(name)
    for role, keys in _COMPILED[convention].roles.items():
        if k in keys:
            return role
    return None


def export_name(role: str) -> str:
    """The name written for ``role`` on export: CMU's (``spine_base`` is ``Spine`` instead of
    ``LowerBack`` in :func:`export_names` when the spine has only two joints)."""
    if role not in ROLES:
        raise SkeletonError(unknown_choice("role", role, ROLES))
    table: Mapping[str, tuple[str, ...]] = CONVENTIONS[EXPORT_CONVENTION]["roles"]  # type: ignore[assignment]
    for side in SIDES:
        if role.startswith(side + "_"):
            return _expand(table[role[len(side) + 1:]][0], side)
    return table[role][0]


def _is_ancestor(parents: Sequence[int], a: int, b: int) -> bool:
    """Whether joint ``a`` is a proper ancestor of joint ``b``."""
    j = int(parents[b])
    while j >= 0 and j != a:
        j = int(parents[j])
    return j == a


def _between(parents: Sequence[int], lo: int, hi: int) -> list[int]:
    """Joints strictly between ancestor ``lo`` and descendant ``hi``, top-down; [] if unrelated."""
    path: list[int] = []
    j = int(parents[hi])
    while j >= 0 and j != lo:
        path.append(j)
        j = int(parents[j])
    return path[::-1] if j == lo else []


def export_names(skeleton: Skeleton) -> tuple[str, ...]:
    """Joint names for export: role joints get :func:`export_name`, the rest keep their names.

    The spine is named like CMU's from the top: ``chest`` is ``Spine1``, the joint below it
    ``Spine``, and ``spine_base`` ``LowerBack`` when the spine has three or more joints (so both
    ``LowerBack Spine Spine1`` and ``Spine Spine1`` skeletons keep their names). Joints between
    ``neck`` and ``head`` become ``Neck1``; other names lose a namespace prefix; clashes get
    ``_2``, ``_3``. When no convention fits, every joint keeps its (sanitised) name.
    """
    try:
        roles = find_roles(skeleton)
    except SkeletonError:
        roles = {}
    base = [_sanitise(strip_prefix(n)) or "joint" for n in skeleton.names]
    fixed: dict[int, str] = {j: export_name(r) for r, j in roles.items()}
    lo, hi = roles.get("spine_base"), roles.get("chest")
    if lo is not None and hi is not None and _is_ancestor(skeleton.parents, lo, hi):
        chain = [hi, *_between(skeleton.parents, lo, hi)[::-1], lo]  # top down, chest first
        fixed[hi] = _CMU_SPINE[0]
        fixed[chain[1]] = _CMU_SPINE[1]
        if len(chain) >= 3:
            fixed[lo] = _CMU_SPINE[2]
    if "neck" in roles and "head" in roles:
        for j in _between(skeleton.parents, roles["neck"], roles["head"]):
            base[j] = _NECK_FILLER
    used = set(fixed.values())
    out: list[str] = []
    for j in range(skeleton.n_joints):
        if j in fixed:
            out.append(fixed[j])
            continue
        name, k = base[j], 2
        while name in used:
            name, k = f"{base[j]}_{k}", k + 1
        used.add(name)
        out.append(name)
    return tuple(out)


def _sanitise(name: str) -> str:
    """A BVH-safe single token: whitespace and braces become ``_``."""
    return re.sub(r"[\s{}]", "_", name)
