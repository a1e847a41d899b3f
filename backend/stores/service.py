"""Store registration and lookup (services never commit; the caller's boundary does)."""

from __future__ import annotations

import shutil
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from backend.stores.models import Store, StoreZone
from backend.stores.spec import StoreSpec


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


def get_store_spec(db: Session, store_id: str) -> StoreSpec:
    """The validated store.json of a store; LookupError if there is no such store."""
    store = db.get(Store, store_id)
    if store is None:
        raise LookupError(f"no store {store_id!r}")
    return StoreSpec.model_validate(store.spec)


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
