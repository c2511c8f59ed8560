"""The model: a generated set resolved, its compiled code loaded and checked, its parameters
resolved, as one object (QRMModel, in the shape of Pinocchio's Model; per-run state lives
in the simulation).

  sets.py       the one resolver (generated_set: None, a generated directory or a model
                file -> a generated set; the deriver hook) and the layout (read, checked)
  compiled.py   the CasADi module, the C extension and library; Kernels, one backend's view
  cache.py      the compile cache: the model library and closed loops (on formats.cache)
  methods.py    the numpy methods: batches, both backends, the pitch guard
  params.py     the one parameter resolution (Parameters) and the parsed-file memo
  qrm_model.py  QRMModel: the set, layout, sizes, names, CasADi functions, parameters
  loading.py    load_model(): the public entry (runtime.load_model)
  shared.py     shared_model(): the memoized default-parameter model the closed loop uses
"""
