"""Running the model: the experiments and ``simulate`` (``experiments``), results
(``result``), batches (``batch``), stepping sessions (``stepping``), Gymnasium environments
(``envs``), machining runs (``machining``) and the EDM operating point (``operating_point``)."""
