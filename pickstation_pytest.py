"""The pickstation pytest plugin (registered under the ``pytest11`` entry point, so installing
pickstation makes it available in any pytest run): fixtures that build regression scenes and
run episodes for a user's own detector, selector or planner.

```python
def test_my_detector_clears_two_objects(pick_episode):
    result = pick_episode("two_objects", detector=MyDetector())
    assert_cleared(result)
```

Nothing heavy is imported when pytest loads the plugin: each fixture imports what it needs
when a test asks for it.
"""

from __future__ import annotations

import pytest


@pytest.fixture
def pick_scene():
    """``pick_scene(name, seed=None)``: a named regression scene's :class:`Scenario`."""
    from station.testing.scenes import regression_scene

    return regression_scene


@pytest.fixture
def pick_episode():
    """``pick_episode(scene, **kw)``: :func:`station.testing.run_pick` (an EpisodeResult)."""
    from station.testing.episodes import run_pick

    return run_pick


@pytest.fixture
def track_trial():
    """``track_trial(scene, seed=..., **kw)``: :func:`station.testing.run_track`."""
    from station.testing.episodes import run_track

    return run_track
