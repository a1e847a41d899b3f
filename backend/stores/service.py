"""Store registration and lookup (services never commit; the caller's boundary does)."""

from __future__ import annotations

import shutil
import threading
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from backend.domain.spec import StoreSpec
from backend.stores.models import Store, StoreZone


def get_store(db: Session, store_id: str) -> Store | None:
    """The store row with its zones, or None."""
    return db.execute(
        select(Store).where(Store.id == store_id).options(selectinload(Store.zones))
    ).scalar_one_or_none()


def list_stores(db: Session) -> list[Store]:
    """All stores, by name."""
    return list(
        db.execute(select(Store).options(selectinload(Store.zones)).order_by(Store.name)).scalars()
    )


# Parsed specs by store id, valid while the row's updated_at is unchanged: every analytics
# request needs its store's geometry, and decoding + validating store.json was 13 % of the
# API's CPU under `egocart bench load`.
_SPEC_CACHE: dict[str, tuple[object, StoreSpec]] = {}
_SPEC_LOCK = threading.Lock()


def get_store_spec(db: Session, store_id: str) -> StoreSpec:
    """The validated store.json of a store; LookupError if there is no such store."""
    stamp = db.execute(select(Store.updated_at).where(Store.id == store_id)).first()
    if stamp is None:
        raise LookupError(f"no store {store_id!r}")
    with _SPEC_LOCK:
        hit = _SPEC_CACHE.get(store_id)
    if hit is not None and hit[0] == stamp[0]:
        return hit[1]
    store = db.get(Store, store_id)
    if store is None:
        raise LookupError(f"no store {store_id!r}")
    spec = StoreSpec.model_validate(store.spec)
    with _SPEC_LOCK:
        _SPEC_CACHE[store_id] = (stamp[0], spec)
    return spec


def store_dir(stores_root: Path, store_id: str) -> Path:
    return stores_root / store_id


def upsert_store(
    db: Session, *, spec: StoreSpec, stores_root: Path, source_dir: Path | None
) -> Store:
    """Create or update a store from its spec; images are copied beside a copy of store.json."""
    dest = store_dir(stores_root, spec.slug)
    dest.mkdir(parents=True, exist_ok=True)
    if source_dir is not None:
        for ref in (spec.floorplan, spec.zones_image):
            if ref is not None:
                src = Path(source_dir) / ref.file
                if not src.is_file():
                    raise FileNotFoundError(f"store image {src} is missing")
                if src.resolve() != (dest / ref.file).resolve():
                    shutil.copyfile(src, dest / ref.file)
    spec.dump(dest / "store.json")

    store = db.get(Store, spec.slug)
    if store is None:
        store = Store(id=spec.slug)
        db.add(store)
    store.name = spec.name
    store.width_m = spec.width_m
    store.height_m = spec.height_m
    store.floorplan_file = spec.floorplan.file if spec.floorplan else None
    store.floorplan_pixel_to_metre = spec.floorplan.pixel_to_metre if spec.floorplan else None
    store.zones_image_file = spec.zones_image.file if spec.zones_image else None
    store.obstacles = [o.model_dump(mode="json") for o in spec.obstacles]
    store.spec = spec.model_dump(mode="json")
    db.flush()
    existing = {
        z.zone_index: z
        for z in db.execute(select(StoreZone).where(StoreZone.store_id == spec.slug)).scalars()
    }
    for zone in spec.zones:
        row = existing.pop(zone.id, None) or StoreZone(store_id=spec.slug, zone_index=zone.id)
        row.name, row.department, row.color = zone.name, zone.department, zone.color
        row.polygon = [list(p) for p in zone.polygon]
        db.add(row)
    for stale in existing.values():
        db.delete(stale)
    db.flush()
    return store


def register_store_dir(db: Session, *, source_dir: Path, stores_root: Path) -> Store:
    """Register a folder holding store.json (+ floorplan.png, zones.png)."""
    spec = StoreSpec.load(Path(source_dir) / "store.json")
    return upsert_store(db, spec=spec, stores_root=stores_root, source_dir=Path(source_dir))


DEFAULT_ZONE_COLOR = "#4477aa"


def create_store(
    db: Session,
    *,
    stores_root: Path,
    slug: str,
    name: str,
    width_m: float,
    height_m: float,
    zones: list[dict[str, object]] | None,
) -> Store:
    """A new store; without zones it gets one zone covering the whole floor."""
    if db.get(Store, slug) is not None:
        raise ValueError(f"a store with id {slug!r} already exists")
    zone_list = zones or [
        {
            "zone_index": 0,
            "name": "Whole store",
            "department": "store",
            "color": DEFAULT_ZONE_COLOR,
            "polygon": [(0, 0), (width_m, 0), (width_m, height_m), (0, height_m)],
        }
    ]
    spec = StoreSpec.model_validate(
        {
            "slug": slug,
            "name": name,
            "width_m": width_m,
            "height_m": height_m,
            "zones": [_zone_spec(z) for z in zone_list],
        }
    )
    return upsert_store(db, spec=spec, stores_root=stores_root, source_dir=None)


def _zone_spec(z: dict[str, object]) -> dict[str, object]:
    return {
        "id": z["zone_index"],
        "name": z["name"],
        "department": z["department"],
        "color": z["color"],
        "polygon": z["polygon"],
    }


def set_zones(
    db: Session, *, stores_root: Path, store_id: str, zones: list[dict[str, object]]
) -> Store:
    """Replace a store's zones (ids must be 0..n-1); the zone map image no longer applies."""
    spec = get_store_spec(db, store_id)
    data = spec.model_dump(mode="json")
    data["zones"] = [_zone_spec(z) for z in zones]
    data["zones_image"] = None
    return upsert_store(
        db, spec=StoreSpec.model_validate(data), stores_root=stores_root, source_dir=None
    )


def set_floorplan(
    db: Session,
    *,
    stores_root: Path,
    store_id: str,
    image: bytes,
    width_m: float | None = None,
    height_m: float | None = None,
) -> Store:
    """Store a floor plan image spanning the store's extent (optionally resizing the store)."""
    import io

    from PIL import Image, UnidentifiedImageError

    spec = get_store_spec(db, store_id)
    try:
        with Image.open(io.BytesIO(image)) as im:
            if im.width * im.height > 40_000_000:
                raise ValueError("the floor plan image is too large (over 40 megapixels)")
            im.load()
            rgb = im.convert("RGB")
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError("the floor plan must be a PNG or JPEG image") from exc
    data = spec.model_dump(mode="json")
    w_m = width_m or spec.width_m
    h_m = height_m or spec.height_m
    data["width_m"], data["height_m"] = w_m, h_m
    data["floorplan"] = {
        "file": "floorplan.png",
        "width_px": rgb.width,
        "height_px": rgb.height,
        # col -> x = col * w/W ; row -> y = h - row * h/H (y up, origin bottom-left)
        "pixel_to_metre": [[w_m / rgb.width, 0.0, 0.0], [0.0, -h_m / rgb.height, h_m]],
    }
    dest = store_dir(stores_root, store_id)
    dest.mkdir(parents=True, exist_ok=True)
    tmp = dest / "floorplan.png.tmp"
    rgb.save(tmp, format="PNG")
    tmp.replace(dest / "floorplan.png")
    return upsert_store(
        db, spec=StoreSpec.model_validate(data), stores_root=stores_root, source_dir=None
    )
