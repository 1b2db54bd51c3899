import glob, collections, math, numpy as np
from prismatic_cab.data.vpt.jsonl import read_jsonl, jsonl_to_actions
from prismatic_cab.actions import ActionTokenizer
tok = ActionTokenizer()
def H(c):
    n = sum(c.values()); return -sum(v/n*math.log(v/n) for v in c.values())
allb, allm = collections.Counter(), collections.Counter()
bytask = collections.defaultdict(collections.Counter); bygui = collections.defaultdict(collections.Counter)
mtask = collections.defaultdict(collections.Counter)
files = sorted(glob.glob('/work/dart/rec_intended/testbed/*.jsonl'))[::2]
for f in files:
    a = jsonl_to_actions(read_jsonl(f), f)
    b, m = tok.encode_batch(a.keys, a.camera) if hasattr(a,'keys') else tok.encode_batch(a[0], a[1])
    task = f.split('/')[-1].rsplit('-s0',1)[0]
    for i,(x,y) in enumerate(zip(b,m)):
        allb[x]+=1; allm[y]+=1; bytask[task][x]+=1; mtask[task][y]+=1; bygui[(task,bool(a.gui_open[i]))][x]+=1
n=sum(allb.values())
print('files',len(files),'steps',n)
print('H(button) marginal %.3f  H(mouse) %.3f'%(H(allb),H(allm)))
print('H(button|task) %.3f  H(mouse|task) %.3f'%(sum(sum(c.values())/n*H(c) for c in bytask.values()), sum(sum(c.values())/n*H(c) for c in mtask.values())))
print('H(button|task,gui) %.3f'%(sum(sum(c.values())/n*H(c) for c in bygui.values())))
print('top buttons', [(tok.buttons.decode(np.array([k]))[0].nonzero()[0].tolist(), v/n) for k,v in allb.most_common(6)])
