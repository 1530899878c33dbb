"""Dataset and technique ids: slugs of the names users give."""

import re

from .errors import VprError

_NOT_ALLOWED = re.compile(r"[^a-z0-9_-]")
MAX_LENGTH = 100  # a partition folder `technique=<id>` must stay within the file systems' 255 bytes


def slugify(name: str, what: str = "name") -> str:
    """Lowercase `name` and replace every character outside a-z, 0-9, `_`, `-` by `_`.

    `SPEDTEST` -> `spedtest`, `AlexNet_VPR` -> `alexnet_vpr`, `ap-gem-r101` stays. Names that
    slug to nothing or to a run of dots/underscores only are refused, so an id can never
    name a parent folder; so are ids longer than MAX_LENGTH.
    """
    slug = _NOT_ALLOWED.sub("_", str(name).strip().lower())
    if not slug or not re.search(r"[a-z0-9]", slug):
        raise VprError(f"{what} {name!r} has no letters or digits to make an id from")
    if len(slug) > MAX_LENGTH:
        raise VprError(f"{what} {name[:40]!r}... is {len(slug)} characters long; ids have at most {MAX_LENGTH} "
                       "(they name lake folders)")
    return slug
