"""The rerun views of a session, one module per panel family; each function returns one
blueprint view (rerun's examples' style: one function per view).

* :mod:`.walk`: Fig. 3, the Yes−No walk and the fixed process;
* :mod:`.probabilities`: P(action | state) per block and particle, Figs. 8-10 per
  action, Q values;
* :mod:`.memory`: the memory block (P(consistent | pair) or P(word | object)) and its Q;
* :mod:`.text`: the turn log and the session document.

Every plot has a legend or a title that says what each series is, and a title that
names its axes (rerun has no axis titles): ``y by x``. Probability axes are 0..1.
"""
