"""Dashboard summaries: the gate funnel, pass rates and gate-metric distributions."""

from __future__ import annotations

from fastapi import APIRouter

from api.deps import IdQuery, ReadAccess, SessionDep
from api.schemas.responses import GateOut, StatsOut
from services import queries

router = APIRouter(prefix="/stats", tags=["stats"], dependencies=[ReadAccess])


@router.get("", response_model=StatsOut)
def get_stats(session: SessionDep, batch_id: IdQuery = None) -> StatsOut:
    s = queries.stats(session, batch_id)
    funnel = [GateOut.model_validate(g, from_attributes=True) for g in s.funnel]  # pass_rate is a property
    return StatsOut(
        batch_id=batch_id,
        total=s.total,
        states=s.states,
        funnel=funnel,
        rejection_reasons=s.rejection_reasons,
        distributions=s.distributions,
        imported=s.imported,
        tracking_paths=s.tracking_paths,
    )
