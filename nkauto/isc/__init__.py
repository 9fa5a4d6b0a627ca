"""In-situ classification (seed §6.2-6.3) as pure algorithms on numbers and numpy arrays.

- :mod:`.model`: the rover motion model the predictor uses (differential tracks with track
  factors), one-step prediction and body-frame residuals;
- :mod:`.estimate`: recursive least squares of the two track factors, slip, lateral drift;
- :mod:`.propagation`: the fault-propagation law that turns a tendency into a severity;
- :mod:`.hypotheses`: fault hypotheses verified over several windows, dropped when the
  evidence vanishes;
- :mod:`.predictor`: the model-based predictor-corrector that ties them together;
- :mod:`.link`: the ground link (one-way delay, extra delay, blackouts) on the simulated clock.

Nothing here imports py_trees, plugins or the world.
"""
from nkauto.isc.estimate import TrackFactorEstimator, fit_track_factors
from nkauto.isc.hypotheses import CATEGORIES, Evidence, Hypothesis, HypothesisTracker
from nkauto.isc.link import Blackout, Link
from nkauto.isc.model import body_residual, predict_pose
from nkauto.isc.predictor import Predictor, WindowFeatures
from nkauto.isc.propagation import cross_track_growth, severity

__all__ = ["CATEGORIES", "Blackout", "Evidence", "Hypothesis", "HypothesisTracker", "Link", "Predictor",
           "TrackFactorEstimator", "WindowFeatures", "body_residual", "cross_track_growth",
           "fit_track_factors", "predict_pose", "severity"]
